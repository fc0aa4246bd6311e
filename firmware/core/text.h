/* One line of text for an ERROR frame, without printf (the core links no stdio): strings,
 * integers and doubles (as Python's repr prints them: the reference device's texts) into a
 * fixed buffer. */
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
text *text_hex(text *t, uint32_t v, unsigned digits); /* 0x-prefixed; 0 digits: as needed */
text *text_f(text *t, double v);  /* repr(v) */
text *text_f2(text *t, double v); /* %.2f */

#endif
