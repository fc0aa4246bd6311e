/* A single-producer single-consumer byte ring (one side in an interrupt, the other in the
 * main loop): indices grow freely and wrap by the power-of-two size; each side writes only
 * its own index, after the data (a compiler barrier orders them; a Cortex-M4 has one core
 * and no store reordering that another context could see). */
#ifndef RING_H
#define RING_H

#include <stddef.h>
#include <stdint.h>

#define RING_BARRIER() __asm__ __volatile__("" ::: "memory")

typedef struct {
    uint8_t *buf;
    uint32_t mask; /* size - 1, size a power of two */
    volatile uint32_t head; /* written by the producer */
    volatile uint32_t tail; /* written by the consumer */
} ring;

static inline void ring_init(ring *r, uint8_t *buf, uint32_t size)
{
    r->buf = buf;
    r->mask = size - 1;
    r->head = r->tail = 0;
}
static inline uint32_t ring_used(const ring *r) { return r->head - r->tail; }
static inline uint32_t ring_free(const ring *r) { return r->mask + 1 - (r->head - r->tail); }

/* producer: append n bytes if they fit (all or nothing) */
static inline int ring_write(ring *r, const uint8_t *data, uint32_t n)
{
    if (ring_free(r) < n)
        return 0;
    uint32_t h = r->head;
    for (uint32_t i = 0; i < n; i++)
        r->buf[(h + i) & r->mask] = data[i];
    RING_BARRIER();
    r->head = h + n;
    return 1;
}

static inline int ring_put(ring *r, uint8_t b)
{
    if (ring_free(r) == 0)
        return 0;
    r->buf[r->head & r->mask] = b;
    RING_BARRIER();
    r->head = r->head + 1;
    return 1;
}

/* consumer: the contiguous bytes that can be read now (up to the wrap) */
static inline const uint8_t *ring_peek(const ring *r, uint32_t *n)
{
    uint32_t t = r->tail, used = r->head - t;
    uint32_t off = t & r->mask, to_end = r->mask + 1 - off;
    *n = used < to_end ? used : to_end;
    return r->buf + off;
}

static inline void ring_consume(ring *r, uint32_t n)
{
    RING_BARRIER();
    r->tail = r->tail + n;
}

static inline int ring_get(ring *r, uint8_t *b)
{
    if (r->head == r->tail)
        return 0;
    *b = r->buf[r->tail & r->mask];
    RING_BARRIER();
    r->tail = r->tail + 1;
    return 1;
}

#endif
