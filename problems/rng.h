/* Small deterministic PRNG for the problem generators: xoshiro256**
 * seeded through splitmix64. The same seed gives the same stream on every
 * platform (no libc rand()). */
#ifndef ED_RNG_H
#define ED_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
} ed_rng;

/* Seeds the four words from splitmix64(seed); stream selects an
 * independent substream for the same seed (e.g. per generator stage). */
void ed_rng_seed(ed_rng *r, uint64_t seed, uint64_t stream);
uint64_t ed_rng_next(ed_rng *r);
/* Uniform double in [0, 1) with 53 random bits. */
double ed_rng_uniform(ed_rng *r);
/* Uniform integer in [0, n) without modulo bias; n > 0. */
uint64_t ed_rng_below(ed_rng *r, uint64_t n);
/* Standard normal (Box-Muller, no cached second value). */
double ed_rng_normal(ed_rng *r);
/* In-place Fisher-Yates shuffle of the first n ints. */
void ed_rng_shuffle_int(ed_rng *r, int *a, int n);

#endif
