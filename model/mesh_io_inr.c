/* INRIMAGE-4 scalar images (the format of CGAL's skull_2.9.inr).
 *
 * The header is text in blocks of 256 bytes: it starts "#INRIMAGE-4#{\n",
 * holds "KEY=value" lines, and ends with "##}\n", padded with newlines so
 * the header is a multiple of 256 bytes. Keys read here:
 *   XDIM YDIM ZDIM  sizes (> 0)          VDIM   must be 1 (scalar)
 *   TYPE   float | unsigned fixed | signed fixed
 *   PIXSIZE  "32 bits" or "64 bits" for float, "8 bits" or "16 bits" for fixed
 *   CPU    decm | pc | alpha (little endian), sun | sgi | mips (big endian)
 *   VX VY VZ  voxel size (default 1)     SCALE and others: ignored
 * Voxel data follows the header, x fastest, then y, then z. Every type is
 * converted to float. Errors: "path:line: problem" (header lines counted
 * from 1), or "path: truncated: expected N bytes of voxel data, got M". */
#include "mesh_io.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void ed_image_free(ed_image *im)
{
    if (!im)
        return;
    free(im->data);
    memset(im, 0, sizeof *im);
}

static int host_little_endian(void)
{
    const uint16_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

static int parse_pos_int(const char *v, long *out)
{
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    while (*end == ' ' || *end == '\t' || *end == '\r')
        end++;
    if (end == v || *end || errno || x <= 0)
        return 0;
    *out = x;
    return 1;
}

static int parse_pos_double(const char *v, double *out)
{
    char *end;
    double x = strtod(v, &end);
    while (*end == ' ' || *end == '\t' || *end == '\r')
        end++;
    if (end == v || *end || !isfinite(x) || x <= 0)
        return 0;
    *out = x;
    return 1;
}

int ed_read_inr(const char *path, ed_image *im, ed_err *err)
{
    memset(im, 0, sizeof *im);
    FILE *f = fopen(path, "rb");
    if (!f)
        return ed_errf(err, "%s: cannot open: %s", path, strerror(errno));
    int rc = -1;
    char *hdr = NULL;
    unsigned char *raw = NULL;
    float *data = NULL;
    size_t hlen = 0, hcap = 0;
    static const char magic[] = "#INRIMAGE-4#{";
    static const char endmark[] = "##}\n";
    char *end = NULL;

    /* Read 256-byte blocks until the end mark appears. */
    for (int blocks = 0; !end; blocks++) {
        if (blocks >= 64) {
            ed_errf(err, "%s:1: header end \"##}\" not found in the first %d bytes", path,
                    64 * 256);
            goto done;
        }
        if (hlen + 257 > hcap) {
            hcap = hcap ? 2 * hcap : 1024;
            char *nb = realloc(hdr, hcap);
            if (!nb) {
                ed_errf(err, "%s: out of memory", path);
                goto done;
            }
            hdr = nb;
        }
        size_t got = fread(hdr + hlen, 1, 256, f);
        hlen += got;
        hdr[hlen] = '\0';
        if (blocks == 0 && (hlen < sizeof magic - 1 || memcmp(hdr, magic, sizeof magic - 1))) {
            ed_errf(err, "%s:1: not an INRIMAGE-4 file: expected it to start with \"%s\"", path,
                    magic);
            goto done;
        }
        if (memchr(hdr, '\0', hlen)) {
            int line = 1;
            for (size_t i = 0; i < hlen && hdr[i]; i++)
                line += hdr[i] == '\n';
            ed_errf(err, "%s:%d: NUL byte in the text header", path, line);
            goto done;
        }
        end = strstr(hdr, endmark);
        if (!end && got < 256) {
            int line = 1;
            for (size_t i = 0; i < hlen; i++)
                line += hdr[i] == '\n';
            ed_errf(err, "%s:%d: truncated header: end of file before \"##}\"", path, line);
            goto done;
        }
    }
    size_t header_bytes = hlen; /* a multiple of 256 */
    *end = '\0';

    long dim[4] = {0, 0, 0, 1};
    double vox[3] = {1, 1, 1};
    int is_float = -1, is_signed = 0, bits = 0, little = -1;
    int line = 1;
    char *p = hdr + sizeof magic - 1;
    if (*p == '\n') {
        p++;
        line++;
    }
    while (*p) {
        char *nl = strchr(p, '\n');
        if (nl)
            *nl = '\0';
        char *eq = strchr(p, '=');
        if (*p && *p != '#') {
            if (!eq) {
                ed_errf(err, "%s:%d: expected KEY=value in the header, got \"%.40s\"", path, line,
                        p);
                goto done;
            }
            *eq = '\0';
            const char *k = p, *v = eq + 1;
            if (!strcmp(k, "XDIM") || !strcmp(k, "YDIM") || !strcmp(k, "ZDIM") ||
                !strcmp(k, "VDIM")) {
                int which = k[0] == 'X' ? 0 : k[0] == 'Y' ? 1 : k[0] == 'Z' ? 2 : 3;
                if (!parse_pos_int(v, &dim[which]) || dim[which] > 100000) {
                    ed_errf(err, "%s:%d: bad %s=\"%s\" (need a positive integer)", path, line, k,
                            v);
                    goto done;
                }
            } else if (!strcmp(k, "VX") || !strcmp(k, "VY") || !strcmp(k, "VZ")) {
                if (!parse_pos_double(v, &vox[k[1] - 'X'])) {
                    ed_errf(err, "%s:%d: bad %s=\"%s\" (need a positive number)", path, line, k, v);
                    goto done;
                }
            } else if (!strcmp(k, "TYPE")) {
                if (!strcmp(v, "float"))
                    is_float = 1;
                else if (!strcmp(v, "unsigned fixed"))
                    is_float = 0, is_signed = 0;
                else if (!strcmp(v, "signed fixed"))
                    is_float = 0, is_signed = 1;
                else {
                    ed_errf(err, "%s:%d: unsupported TYPE=\"%s\"", path, line, v);
                    goto done;
                }
            } else if (!strcmp(k, "PIXSIZE")) {
                char *e2;
                long b = strtol(v, &e2, 10);
                while (*e2 == ' ')
                    e2++;
                if (e2 == v || strncmp(e2, "bits", 4) ||
                    (b != 8 && b != 16 && b != 32 && b != 64)) {
                    ed_errf(err, "%s:%d: bad PIXSIZE=\"%s\" (need 8, 16, 32 or 64 bits)", path,
                            line, v);
                    goto done;
                }
                bits = (int)b;
            } else if (!strcmp(k, "CPU")) {
                if (!strcmp(v, "decm") || !strcmp(v, "pc") || !strcmp(v, "alpha"))
                    little = 1;
                else if (!strcmp(v, "sun") || !strcmp(v, "sgi") || !strcmp(v, "mips"))
                    little = 0;
                else {
                    ed_errf(err, "%s:%d: unknown CPU=\"%s\"", path, line, v);
                    goto done;
                }
            }
            /* SCALE, XO/YO/ZO, TX.. and others: ignored. */
        }
        if (!nl)
            break;
        p = nl + 1;
        line++;
    }
    for (int i = 0; i < 3; i++)
        if (!dim[i]) {
            ed_errf(err, "%s:%d: header lacks %cDIM", path, line, 'X' + i);
            goto done;
        }
    if (dim[3] != 1) {
        ed_errf(err, "%s:%d: VDIM=%ld: only scalar images (VDIM=1) are supported", path, line,
                dim[3]);
        goto done;
    }
    if (is_float < 0) {
        ed_errf(err, "%s:%d: header lacks TYPE", path, line);
        goto done;
    }
    if (!bits) {
        ed_errf(err, "%s:%d: header lacks PIXSIZE", path, line);
        goto done;
    }
    if ((is_float && bits != 32 && bits != 64) || (!is_float && bits != 8 && bits != 16)) {
        ed_errf(err, "%s:%d: unsupported combination TYPE=%s PIXSIZE=%d bits", path, line,
                is_float    ? "float"
                : is_signed ? "signed fixed"
                            : "unsigned fixed",
                bits);
        goto done;
    }
    if (little < 0) {
        if (bits > 8) {
            ed_errf(err, "%s:%d: header lacks CPU (byte order)", path, line);
            goto done;
        }
        little = 1;
    }

    size_t n = (size_t)dim[0] * (size_t)dim[1] * (size_t)dim[2];
    size_t bpv = (size_t)bits / 8;
    size_t need = n * bpv;
    /* Check the size first so a garbage header cannot ask for a huge buffer. */
    long here = ftell(f);
    if (here >= 0 && fseek(f, 0, SEEK_END) == 0) {
        long fend = ftell(f);
        if (fend >= here && (size_t)(fend - here) < need) {
            ed_errf(err, "%s: truncated: expected %zu bytes of voxel data, got %ld", path, need,
                    fend - here);
            goto done;
        }
        if (fseek(f, here, SEEK_SET) != 0) {
            ed_errf(err, "%s: cannot seek back to the voxel data: %s", path, strerror(errno));
            goto done;
        }
    }
    raw = malloc(need ? need : 1);
    data = malloc(sizeof *data * (n ? n : 1));
    if (!raw || !data) {
        ed_errf(err, "%s: out of memory for %zu voxels", path, n);
        goto done;
    }
    size_t got = fread(raw, 1, need, f);
    if (got < need) {
        if (ferror(f))
            ed_errf(err, "%s: read error after the header (%zu bytes): %s", path, header_bytes,
                    strerror(errno));
        else
            ed_errf(err, "%s: truncated: expected %zu bytes of voxel data, got %zu", path, need,
                    got);
        goto done;
    }
    int swap = little != host_little_endian();
    for (size_t i = 0; i < n; i++) {
        unsigned char b[8];
        memcpy(b, raw + i * bpv, bpv);
        if (swap)
            for (size_t j = 0; j < bpv / 2; j++) {
                unsigned char t = b[j];
                b[j] = b[bpv - 1 - j];
                b[bpv - 1 - j] = t;
            }
        float v;
        if (is_float && bits == 32) {
            memcpy(&v, b, 4);
        } else if (is_float) {
            double d;
            memcpy(&d, b, 8);
            v = (float)d;
        } else if (bits == 8) {
            v = is_signed ? (float)(int8_t)b[0] : (float)b[0];
        } else {
            uint16_t u;
            memcpy(&u, b, 2);
            v = is_signed ? (float)(int16_t)u : (float)u;
        }
        if (!isfinite(v)) {
            ed_errf(err, "%s: voxel %zu (x=%zu y=%zu z=%zu) is not finite", path, i,
                    i % (size_t)dim[0], i / (size_t)dim[0] % (size_t)dim[1],
                    i / ((size_t)dim[0] * (size_t)dim[1]));
            goto done;
        }
        data[i] = v;
    }
    im->nx = (int)dim[0];
    im->ny = (int)dim[1];
    im->nz = (int)dim[2];
    im->vx = vox[0];
    im->vy = vox[1];
    im->vz = vox[2];
    im->data = data;
    data = NULL;
    rc = 0;
done:
    fclose(f);
    free(hdr);
    free(raw);
    free(data);
    return rc;
}
