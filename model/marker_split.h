/* The fitting / held-out split of the markers (docs/effects.md): a marker
 * vertex is held out, in every sample, when a hash of (seed, vertex) falls
 * below the held-out fraction. The split depends only on the seed and the
 * vertex numbers, so every run and every stage of a loop sees the same one. */
#ifndef ED_MARKER_SPLIT_H
#define ED_MARKER_SPLIT_H

#include "dataset.h"
#include "err.h"

/* 1 if vertex v is held out. */
int ed_marker_heldout(unsigned long seed, double fraction, int v);

/* Moves the held-out markers of every sample of ds into heldout (an array
 * of ds->nsamples samples holding only markers; free with
 * ed_marker_split_free). fraction 0 holds none out. */
int ed_marker_split(ed_dataset *ds, double fraction, unsigned long seed, ed_sample **heldout,
                    ed_err *err);
void ed_marker_split_free(ed_sample *heldout, int nsamples);

#endif
