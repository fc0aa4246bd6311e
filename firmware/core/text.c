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
    if (digits == 0) /* as few as v needs */
        for (digits = 1; digits < 8 && (v >> (4 * digits)); digits++) {
        }
    for (int i = (int)digits - 1; i >= 0; i--)
        put(t, "0123456789abcdef"[(v >> (4 * i)) & 15u]);
    return t;
}

static double pow10i(int k)
{
    return k >= 0 ? pow(10.0, k) : 1.0 / pow(10.0, -k);
}

/* v > 0 to p significant digits: the digits and the decimal exponent of the first */
static uint64_t round_digits(double v, int p, int *e)
{
    int k = p - 1 - *e;
    double d = round(k >= 0 ? v * pow(10.0, k) : v / pow(10.0, -k));
    if (d >= pow10i(p)) {
        (*e)++;
        return round_digits(v, p, e);
    }
    if (d < pow10i(p - 1)) {
        (*e)--;
        k = p - 1 - *e;
        d = round(k >= 0 ? v * pow(10.0, k) : v / pow(10.0, -k));
    }
    return (uint64_t)d;
}

text *text_f(text *t, double v)
{
    /* Python's repr: the fewest digits that give v back, fixed between 1e-4 and 1e16 */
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
    int e = (int)floor(log10(v)), p;
    uint64_t u = 0;
    for (p = 1; p <= 17; p++) {
        int ep = e;
        u = round_digits(v, p, &ep);
        int k = p - 1 - ep;
        double back = k >= 0 ? (double)u / pow(10.0, k) : (double)u * pow(10.0, -k);
        if (back == v || p == 17) {
            e = ep;
            break;
        }
    }
    char digits[17];
    for (int i = p - 1; i >= 0; i--) {
        digits[i] = (char)('0' + u % 10);
        u /= 10;
    }
    int last = p - 1; /* trailing zeros dropped */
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
        put(t, i <= last ? digits[i] : '0');
    put(t, '.');
    if (last <= e)
        put(t, '0');
    for (int i = e + 1; i <= last; i++)
        put(t, digits[i]);
    return t;
}

text *text_f2(text *t, double v)
{
    /* %.2f of a finite v */
    if (v < 0) {
        put(t, '-');
        v = -v;
    }
    uint64_t c = (uint64_t)round(v * 100.0);
    text_u(t, c / 100);
    put(t, '.');
    put(t, (char)('0' + c / 10 % 10));
    put(t, (char)('0' + c % 10));
    return t;
}
