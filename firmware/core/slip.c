#include "slip.h"

void slip_reset(slip_decoder *d)
{
    d->len = 0;
    d->decoded = 0;
    d->raw = 0;
    d->escaped = 0;
}

static void put(slip_decoder *d, uint8_t b)
{
    if (d->len < WIRE_MAX_FRAME)
        d->body[d->len++] = b;
    d->decoded++;
}

enum slip_result slip_feed(slip_decoder *d, uint8_t byte)
{
    if (byte == SLIP_END) {
        if (d->escaped)
            put(d, SLIP_ESC); /* ESC END: the escape is invalid; keep it, the CRC fails */
        size_t n = d->decoded;
        d->raw = 0;
        d->decoded = 0;
        d->escaped = 0;
        if (n == 0)
            return SLIP_MORE; /* back-to-back ENDs: an empty frame, ignored */
        if (n > WIRE_MAX_FRAME) {
            d->len = 0;
            return SLIP_TOO_LONG;
        }
        return SLIP_FRAME; /* the caller reads body[0 .. len) and calls slip_reset or feeds on */
    }
    if (d->raw == 0)
        d->len = 0; /* the first byte of a new frame: the previous body is gone */
    if (++d->raw > WIRE_MAX_ENCODED) {
        slip_reset(d);
        return SLIP_NO_END;
    }
    if (d->escaped) {
        d->escaped = 0;
        if (byte == SLIP_ESC_END)
            put(d, SLIP_END);
        else if (byte == SLIP_ESC_ESC)
            put(d, SLIP_ESC);
        else { /* invalid escape: both bytes kept as they are */
            put(d, SLIP_ESC);
            if (byte == SLIP_ESC)
                d->escaped = 1;
            else
                put(d, byte);
        }
        return SLIP_MORE;
    }
    if (byte == SLIP_ESC)
        d->escaped = 1;
    else
        put(d, byte);
    return SLIP_MORE;
}

size_t slip_encoded_size(const uint8_t *body, size_t n)
{
    size_t out = 2 + n;
    for (size_t i = 0; i < n; i++)
        out += (body[i] == SLIP_END || body[i] == SLIP_ESC);
    return out;
}

size_t slip_encode(uint8_t *out, const uint8_t *body, size_t n)
{
    size_t j = 0;
    out[j++] = SLIP_END;
    for (size_t i = 0; i < n; i++) {
        uint8_t b = body[i];
        if (b == SLIP_END) {
            out[j++] = SLIP_ESC;
            out[j++] = SLIP_ESC_END;
        } else if (b == SLIP_ESC) {
            out[j++] = SLIP_ESC;
            out[j++] = SLIP_ESC_ESC;
        } else {
            out[j++] = b;
        }
    }
    out[j++] = SLIP_END;
    return j;
}
