#include "hess_pattern.h"

#include <stdlib.h>
#include <string.h>

static int cmp_int(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* Position of row r in column c, by bisection. */
static int find_entry(const ed_hess_pattern *p, int r, int c)
{
    int lo = p->colptr[c], hi = p->colptr[c + 1] - 1;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (p->rowind[mid] == r)
            return mid;
        if (p->rowind[mid] < r)
            lo = mid + 1;
        else
            hi = mid - 1;
    }
    return -1;
}

int ed_hess_pattern_build(const ed_mesh *m, ed_hess_pattern *p, ed_err *err)
{
    memset(p, 0, sizeof *p);
    int nv = m->nv;
    /* Vertex neighbours w <= v of each vertex v (itself included), from tets. */
    int *cnt = ed_calloc((size_t)nv + 1, sizeof(int), err);
    if (!cnt)
        return -1;
    for (int t = 0; t < m->nt; t++)
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++)
                if (m->tet[4 * t + b] <= m->tet[4 * t + a])
                    cnt[m->tet[4 * t + a] + 1]++;
    for (int v = 0; v < nv; v++)
        cnt[v + 1] += cnt[v];
    int *nb = ed_calloc((size_t)cnt[nv], sizeof(int), err);
    int *fill = ed_calloc((size_t)nv, sizeof(int), err);
    if (!nb || !fill) {
        free(cnt);
        free(nb);
        free(fill);
        return -1;
    }
    for (int t = 0; t < m->nt; t++)
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++) {
                int v = m->tet[4 * t + a], w = m->tet[4 * t + b];
                if (w <= v)
                    nb[cnt[v] + fill[v]++] = w;
            }
    /* sort and unique per vertex */
    int *uniq = fill; /* reuse: unique count per vertex */
    for (int v = 0; v < nv; v++) {
        int *s = nb + cnt[v], len = cnt[v + 1] - cnt[v], u = 0;
        qsort(s, (size_t)len, sizeof(int), cmp_int);
        for (int i = 0; i < len; i++)
            if (u == 0 || s[u - 1] != s[i])
                s[u++] = s[i];
        uniq[v] = u;
    }
    p->n = 3 * nv;
    p->colptr = ed_calloc((size_t)p->n + 1, sizeof(int), err);
    if (!p->colptr)
        goto fail;
    for (int v = 0; v < nv; v++)
        for (int c = 0; c < 3; c++) {
            /* column 3v+c: 3 rows for each neighbour w < v, c+1 rows for w = v */
            int rows = 3 * (uniq[v] - 1) + c + 1;
            p->colptr[3 * v + c + 1] = p->colptr[3 * v + c] + rows;
        }
    p->nnz = p->colptr[p->n];
    p->rowind = ed_calloc((size_t)p->nnz, sizeof(int), err);
    p->diag = ed_calloc((size_t)p->n, sizeof(int), err);
    p->tetmap = ed_calloc((size_t)m->nt * 144, sizeof(int), err);
    if (!p->rowind || !p->diag || !p->tetmap)
        goto fail;
    for (int v = 0; v < nv; v++)
        for (int c = 0; c < 3; c++) {
            int col = 3 * v + c, pos = p->colptr[col];
            for (int i = 0; i < uniq[v]; i++) {
                int w = nb[cnt[v] + i];
                int rmax = (w == v) ? c : 2;
                for (int r = 0; r <= rmax; r++)
                    p->rowind[pos++] = 3 * w + r;
            }
            p->diag[col] = pos - 1;
        }
    for (int t = 0; t < m->nt; t++)
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++)
                for (int b = 0; b < 4; b++)
                    for (int k = 0; k < 3; k++) {
                        int row = 3 * m->tet[4 * t + a] + i, col = 3 * m->tet[4 * t + b] + k;
                        p->tetmap[144 * t + 12 * (3 * a + i) + 3 * b + k] =
                            row <= col ? find_entry(p, row, col) : -1;
                    }
    free(cnt);
    free(nb);
    free(fill);
    return 0;
fail:
    free(cnt);
    free(nb);
    free(fill);
    ed_hess_pattern_free(p);
    return -1;
}

void ed_hess_pattern_free(ed_hess_pattern *p)
{
    free(p->colptr);
    free(p->rowind);
    free(p->tetmap);
    free(p->diag);
    memset(p, 0, sizeof *p);
}
