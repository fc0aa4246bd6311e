/* One line of text for an ERROR frame, without printf (the core links no stdio): strings,
 * integers and doubles (9 significant digits, like %.9g) into a fixed buffer. */
#ifndef TEXT_H
#define TEXT_H

#include <stddef.h>
#include <stdint.h>

#define TEXT_MAX 200

typedef struct {
    char buf[TEXT_MAX + 1];
    size_t n;
} text;

void text_init(text *t);
text *text_s(text *t, const char *s);
text *text_u(text *t, uint64_t v);
text *text_i(text *t, int64_t v);
text *text_hex(text *t, uint32_t v, unsigned digits); /* 0x-prefixed */
text *text_f(text *t, double v);

#endif
