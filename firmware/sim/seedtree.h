/* numpy's seed tree in C, bit for bit (psychoclick/seedtree.py): SeedSequence (O'Neill's
 * seed_seq hash) -> PCG64 (128-bit LCG, XSL-RR output) -> Generator.standard_normal (the
 * 256-layer ziggurat), Generator.random and Generator.integers(2**63).
 *
 * The 64 x 64 -> 128-bit multiply of the LCG is written with 32-bit halves: arm-none-eabi
 * gcc has no __int128 on a 32-bit target, and the host runs the same code. */
#ifndef SEEDTREE_H
#define SEEDTREE_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    uint64_t s_hi, s_lo, i_hi, i_lo;
} pcg64;

/* default_rng(SeedSequence(entropy=seed, spawn_key=key[:n_key])), 0 <= seed < 2^64 */
void pcg64_seed(pcg64 *g, uint64_t seed, const uint64_t *key, size_t n_key);
/* default_rng(SeedSequence(seed).spawn(3)[child]): a sensor-noise segment's generator */
void pcg64_child(pcg64 *g, uint64_t seed, unsigned child);
uint64_t pcg64_next(pcg64 *g);
/* Generator.random(): 53 random bits in [0, 1) */
double pcg64_double(pcg64 *g);
/* Generator.standard_normal() */
double pcg64_normal(pcg64 *g);
/* the high 64 bits of a * b (exposed for the tests) */
uint64_t mulhi64(uint64_t a, uint64_t b);

#endif
