#include "text.h"

#include <math.h>

void text_init(text *t)
{
    t->n = 0;
    t->buf[0] = 0;
}

static void put(text *t, char c)
{
    if (t->n < TEXT_MAX) {
        t->buf[t->n++] = c;
        t->buf[t->n] = 0;
    }
}

text *text_s(text *t, const char *s)
{
    while (*s)
        put(t, *s++);
    return t;
}

text *text_u(text *t, uint64_t v)
{
    char d[20];
    int n = 0;
    do {
        d[n++] = (char)('0' + v % 10);
        v /= 10;
    } while (v);
    while (n)
        put(t, d[--n]);
    return t;
}

text *text_i(text *t, int64_t v)
{
    if (v < 0) {
        put(t, '-');
        return text_u(t, (uint64_t)0 - (uint64_t)v);
    }
    return text_u(t, (uint64_t)v);
}

text *text_hex(text *t, uint32_t v, unsigned digits)
{
    put(t, '0');
    put(t, 'x');
    for (int i = (int)digits - 1; i >= 0; i--)
        put(t, "0123456789abcdef"[(v >> (4 * i)) & 15u]);
    return t;
}

text *text_f(text *t, double v)
{
    if (isnan(v))
        return text_s(t, "nan");
    if (v < 0 || (v == 0 && signbit(v))) {
        put(t, '-');
        v = -v;
    }
    if (isinf(v))
        return text_s(t, "inf");
    if (v == 0)
        return text_s(t, "0.0");
    /* 9 significant digits: d = round(v / 10^(e - 8)) with 10^8 <= d < 10^9 */
    int e = (int)floor(log10(v));
    double d = round(v * pow(10.0, 8 - e));
    if (d >= 1e9) {
        e++;
        d = round(v * pow(10.0, 8 - e));
    } else if (d < 1e8) {
        e--;
        d = round(v * pow(10.0, 8 - e));
    }
    char digits[9];
    uint64_t u = (uint64_t)d;
    for (int i = 8; i >= 0; i--) {
        digits[i] = (char)('0' + u % 10);
        u /= 10;
    }
    int last = 8; /* trailing zeros dropped */
    while (last > 0 && digits[last] == '0')
        last--;
    if (e < -4 || e >= 16) {
        put(t, digits[0]);
        if (last > 0) {
            put(t, '.');
            for (int i = 1; i <= last; i++)
                put(t, digits[i]);
        }
        put(t, 'e');
        put(t, e < 0 ? '-' : '+');
        int ae = e < 0 ? -e : e;
        if (ae < 10)
            put(t, '0');
        text_u(t, (uint64_t)ae);
        return t;
    }
    if (e < 0) {
        text_s(t, "0.");
        for (int i = -1; i > e; i--)
            put(t, '0');
        for (int i = 0; i <= last; i++)
            put(t, digits[i]);
        return t;
    }
    for (int i = 0; i <= e; i++)
        put(t, i <= 8 ? digits[i] : '0');
    put(t, '.');
    if (last <= e)
        put(t, '0');
    for (int i = e + 1; i <= last; i++)
        put(t, digits[i]);
    return t;
}
