#include "seedtree.h"

#include <math.h>

#include "ziggurat_tables.h"

#define INIT_A 0x43B0D7E5u
#define MULT_A 0x931E8875u
#define INIT_B 0x8B51F9DDu
#define MULT_B 0x58F38DEDu
#define MIX_MULT_L 0xCA01F9DDu
#define MIX_MULT_R 0x4973F715u
#define POOL_SIZE 4
#define PCG_MULT_HI 0x2360ED051FC65DA4ull
#define PCG_MULT_LO 0x4385DF649FCCF645ull

static uint32_t hashmix(uint32_t value, uint32_t *hc)
{
    value ^= *hc;
    *hc *= MULT_A;
    value *= *hc;
    value ^= value >> 16;
    return value;
}

static uint32_t mix(uint32_t x, uint32_t y)
{
    uint32_t r = MIX_MULT_L * x - MIX_MULT_R * y;
    return r ^ (r >> 16);
}

uint64_t mulhi64(uint64_t a, uint64_t b)
{
    uint64_t a_lo = (uint32_t)a, a_hi = a >> 32, b_lo = (uint32_t)b, b_hi = b >> 32;
    uint64_t p0 = a_lo * b_lo, p1 = a_lo * b_hi, p2 = a_hi * b_lo, p3 = a_hi * b_hi;
    uint64_t mid = (p0 >> 32) + (uint32_t)p1 + (uint32_t)p2;
    return p3 + (p1 >> 32) + (p2 >> 32) + (mid >> 32);
}

static void step(pcg64 *g)
{
    /* state = state * mult + inc, mod 2^128 */
    uint64_t hi = mulhi64(g->s_lo, PCG_MULT_LO) + g->s_lo * PCG_MULT_HI + g->s_hi * PCG_MULT_LO;
    uint64_t lo = g->s_lo * PCG_MULT_LO;
    uint64_t new_lo = lo + g->i_lo;
    g->s_hi = hi + g->i_hi + (new_lo < lo);
    g->s_lo = new_lo;
}

/* words: the assembled entropy (SeedSequence.get_assembled_entropy), n of them */
static void seed_words(pcg64 *g, const uint32_t *words, size_t n)
{
    uint32_t pool[POOL_SIZE], hc = INIT_A;
    for (size_t i = 0; i < POOL_SIZE; i++)
        pool[i] = hashmix(i < n ? words[i] : 0u, &hc);
    for (size_t s = 0; s < POOL_SIZE; s++)
        for (size_t d = 0; d < POOL_SIZE; d++)
            if (s != d)
                pool[d] = mix(pool[d], hashmix(pool[s], &hc));
    for (size_t s = POOL_SIZE; s < n; s++)
        for (size_t d = 0; d < POOL_SIZE; d++)
            pool[d] = mix(pool[d], hashmix(words[s], &hc));
    /* generate_state(4, uint64): 8 words, then PCG64's seeding (pcg64_set_seed) */
    uint32_t w[8], hb = INIT_B;
    for (size_t i = 0; i < 8; i++) {
        uint32_t v = pool[i % POOL_SIZE];
        v ^= hb;
        hb *= MULT_B;
        v *= hb;
        v ^= v >> 16;
        w[i] = v;
    }
    uint64_t init_hi = w[0] | ((uint64_t)w[1] << 32), init_lo = w[2] | ((uint64_t)w[3] << 32);
    uint64_t seq_hi = w[4] | ((uint64_t)w[5] << 32), seq_lo = w[6] | ((uint64_t)w[7] << 32);
    /* inc = (initseq << 1) | 1; state = 0; step; state += initstate; step */
    g->i_hi = (seq_hi << 1) | (seq_lo >> 63);
    g->i_lo = (seq_lo << 1) | 1u;
    g->s_hi = g->s_lo = 0;
    step(g);
    uint64_t lo = g->s_lo + init_lo;
    g->s_hi = g->s_hi + init_hi + (lo < g->s_lo);
    g->s_lo = lo;
    step(g);
}

static size_t put_int(uint32_t *buf, size_t n, uint64_t v)
{
    buf[n++] = (uint32_t)v; /* an int's 32-bit words, little-endian; 0 is one word */
    for (v >>= 32; v; v >>= 32)
        buf[n++] = (uint32_t)v;
    return n;
}

void pcg64_seed(pcg64 *g, uint64_t seed, const uint64_t *key, size_t n_key)
{
    uint32_t words[POOL_SIZE + 2 * 8];
    if (n_key > 8)
        n_key = 8;
    size_t n = put_int(words, 0, seed);
    if (n_key > 0)
        for (; n < POOL_SIZE; n++)
            words[n] = 0; /* numpy pads the run entropy to the pool size under a spawn key */
    for (size_t j = 0; j < n_key; j++)
        n = put_int(words, n, key[j]);
    seed_words(g, words, n);
}

void pcg64_child(pcg64 *g, uint64_t seed, unsigned child)
{
    uint64_t key = child;
    pcg64_seed(g, seed, &key, 1);
}

uint64_t pcg64_next(pcg64 *g)
{
    step(g);
    uint64_t x = g->s_hi ^ g->s_lo;
    unsigned rot = (unsigned)(g->s_hi >> 58);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

double pcg64_double(pcg64 *g)
{
    return (double)(pcg64_next(g) >> 11) * (1.0 / 9007199254740992.0);
}

double pcg64_normal(pcg64 *g)
{
    /* numpy's random_standard_normal (distributions.c) */
    for (;;) {
        uint64_t r = pcg64_next(g);
        unsigned idx = (unsigned)(r & 0xFFu);
        r >>= 8;
        unsigned sign = (unsigned)(r & 1u);
        uint64_t rabs = (r >> 1) & 0x000FFFFFFFFFFFFFull;
        double x = (double)rabs * zig_wi[idx];
        if (sign)
            x = -x;
        if (rabs < zig_ki[idx])
            return x; /* 99.3 % of the draws */
        if (idx == 0) {
            for (;;) {
                double xx = -ZIGGURAT_NOR_INV_R * log1p(-pcg64_double(g));
                double yy = -log1p(-pcg64_double(g));
                if (yy + yy > xx * xx)
                    return ((rabs >> 8) & 1u) ? -(ZIGGURAT_NOR_R + xx) : ZIGGURAT_NOR_R + xx;
            }
        }
        if ((zig_fi[idx - 1] - zig_fi[idx]) * pcg64_double(g) + zig_fi[idx] < exp(-0.5 * x * x))
            return x;
    }
}
