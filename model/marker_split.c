#include "marker_split.h"

#include <stdlib.h>
#include <string.h>

#include "splitmix.h"

int ed_marker_heldout(unsigned long seed, double fraction, int v)
{
    if (!(fraction > 0))
        return 0;
    /* a hash of (seed, vertex) */
    unsigned long long h =
        ed_splitmix64(ed_splitmix64((unsigned long long)seed) ^ (unsigned long long)v);
    return (double)(h >> 11) * 0x1.0p-53 < fraction;
}

int ed_marker_split(ed_dataset *ds, double fraction, unsigned long seed, ed_sample **heldout,
                    ed_err *err)
{
    int J = ds->nsamples;
    ed_sample *ho = calloc((size_t)(J > 0 ? J : 1), sizeof *ho);
    if (!ho)
        return ed_errf(err, "out of memory splitting the markers");
    for (int j = 0; j < J; j++) {
        ed_sample *s = &ds->samples[j];
        int n = s->nmarker, nh = 0;
        for (int q = 0; q < n; q++)
            nh += ed_marker_heldout(seed, fraction, s->marker_v[q]);
        ho[j].index_base = s->index_base;
        ho[j].nmarker = nh;
        ho[j].marker_v = malloc(sizeof(int) * (size_t)(nh > 0 ? nh : 1));
        ho[j].marker = malloc(sizeof(double) * 3 * (size_t)(nh > 0 ? nh : 1));
        if (!ho[j].marker_v || !ho[j].marker) {
            ed_marker_split_free(ho, J);
            return ed_errf(err, "out of memory splitting the markers");
        }
        int a = 0, b = 0;
        for (int q = 0; q < n; q++) {
            int v = s->marker_v[q];
            if (ed_marker_heldout(seed, fraction, v)) {
                ho[j].marker_v[b] = v;
                memcpy(ho[j].marker + 3 * b, s->marker + 3 * q, 3 * sizeof(double));
                b++;
            } else {
                s->marker_v[a] = v;
                memmove(s->marker + 3 * a, s->marker + 3 * q, 3 * sizeof(double));
                a++;
            }
        }
        s->nmarker = a;
        if (a == 0) {
            ed_marker_split_free(ho, J);
            return ed_errf(err, "sample %d: the held-out fraction %.3g leaves no fitting marker", j,
                           fraction);
        }
    }
    *heldout = ho;
    return 0;
}

void ed_marker_split_free(ed_sample *heldout, int nsamples)
{
    if (!heldout)
        return;
    for (int j = 0; j < nsamples; j++)
        ed_sample_free(&heldout[j]);
    free(heldout);
}
