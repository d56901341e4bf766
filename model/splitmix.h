/* splitmix64: a well-mixed 64-bit hash, for seeded choices that do not
 * depend on the order or the threads that make them (held-out markers,
 * the preconditioner's probes). */
#ifndef ED_SPLITMIX_H
#define ED_SPLITMIX_H

static inline unsigned long long ed_splitmix64(unsigned long long z)
{
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

#endif
