/* SLIP framing (RFC 1055) as docs/wire-protocol.md section 1 uses it: frames between END
 * bytes, END sent as ESC ESC_END and ESC as ESC ESC_ESC; empty frames ignored; an invalid
 * escape is kept as it is (so the frame fails its CRC). */
#ifndef SLIP_H
#define SLIP_H

#include <stddef.h>
#include <stdint.h>

#include "wire.h"

#define SLIP_END 0xC0u
#define SLIP_ESC 0xDBu
#define SLIP_ESC_END 0xDCu
#define SLIP_ESC_ESC 0xDDu

/* The decoder keeps one frame body. slip_feed() returns what a byte completed. */
enum slip_result {
    SLIP_MORE = 0,     /* nothing complete yet */
    SLIP_FRAME,        /* a frame: body[0 .. len) */
    SLIP_TOO_LONG,     /* a frame ended whose body is longer than WIRE_MAX_FRAME (discarded) */
    SLIP_NO_END,       /* WIRE_MAX_ENCODED bytes without an END: discarded */
};

typedef struct {
    uint8_t body[WIRE_MAX_FRAME];
    size_t len;      /* decoded bytes kept (at most WIRE_MAX_FRAME) */
    size_t decoded;  /* decoded bytes of this frame, kept or not */
    size_t raw;      /* encoded bytes of this frame since the last END */
    uint8_t escaped; /* the last byte was ESC */
} slip_decoder;

void slip_reset(slip_decoder *d);
enum slip_result slip_feed(slip_decoder *d, uint8_t byte);
/* bytes of a frame begun and not ended */
static inline size_t slip_pending(const slip_decoder *d) { return d->raw; }

/* The encoded size of a body, END bytes included. */
size_t slip_encoded_size(const uint8_t *body, size_t n);
/* Encode body into out (room for slip_encoded_size), return the bytes written. */
size_t slip_encode(uint8_t *out, const uint8_t *body, size_t n);

#endif
