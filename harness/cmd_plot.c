/* edbench plot RUN... -o FILE.{png,pdf,svg} [--title T] [--x time|iter|both] [--log on|off]
 *
 * Convergence figure in the style of the paper's Fig. 6: objective against
 * time and against iteration, one line per run (the inexact objective the
 * method itself sees), the exact objectives (iteration 0, watchdog checks,
 * the last row) as point markers in the same colour on top.
 *
 * Beside FILE it leaves what gnuplot was given, so a figure can be restyled
 * by hand: FILE-without-extension.gp and FILE-without-extension.data/, one
 * whitespace-separated LABEL.dat per run (every row of iterations.csv; NaN
 * where the CSV field was empty). The script is written to be run from the
 * folder it lies in: cd DIR && gnuplot NAME.gp. */

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "atomic_file.h"
#include "cli.h"
#include "err.h"
#include "fsutil.h"
#include "gnuplot_run.h"
#include "log.h"
#include "run_files.h"

#ifndef EDBENCH_GNUPLOT
#define EDBENCH_GNUPLOT ""
#endif

#define PATHMAX 4096
#define MARKERS_MAX 30 /* exact methods: markers on about this many rows */

typedef struct {
    double iter, time, obj, inexact, exact, krel;
    int mark;
} plot_row;

typedef struct {
    const char *dir;
    char folder[256]; /* basename of dir */
    char label[512];  /* legend text */
    char file[300];   /* data file name inside the .data folder */
    char dataset[PATHMAX];
    plot_row *rows;
    int n, cap;
} plot_run;

enum { TERM_PNG, TERM_PDF, TERM_SVG };

static void help(void)
{
    puts("usage: edbench plot RUN... -o FILE.{png,pdf,svg} [options]\n"
         "  Objective against time and against iteration (log scale), one line per run\n"
         "  (the inexact objective), the exact objectives as markers on top.\n"
         "options:\n"
         "  -o FILE             output; the extension picks the format (png, pdf, svg)\n"
         "  --title T           figure title (default: the dataset, if all runs share one)\n"
         "  --x time|iter|both  which panels (default both, side by side)\n"
         "  --log on|off        log-scale objective axis (default on)\n"
         "Writes FILE, FILE-without-extension.gp (gnuplot script, run it from its folder)\n"
         "and FILE-without-extension.data/LABEL.dat (the plotted columns).\n"
         "Legend labels: the method (from summary.json or meta.json, with any part\n"
         "overridden on the command line appended), else the run folder's name.\n"
         "gnuplot: " EDBENCH_GNUPLOT " (configure time; the environment variable\n"
         "EDBENCH_GNUPLOT overrides it).");
}

/* ---- small helpers ---------------------------------------------------- */

static void copy_str(char *dst, size_t n, const char *src)
{
    snprintf(dst, n, "%s", src ? src : "");
}

static void basename_of(const char *path, char *out, size_t n)
{
    char buf[PATHMAX];
    copy_str(buf, sizeof buf, path);
    size_t len = strlen(buf);
    while (len > 1 && buf[len - 1] == '/')
        buf[--len] = 0;
    const char *s = strrchr(buf, '/');
    copy_str(out, n, s && s[1] ? s + 1 : buf);
}

/* A gnuplot single-quoted string: only ' needs escaping, as ''. */
static void gp_quote(FILE *f, const char *s)
{
    fputc('\'', f);
    for (; *s; s++) {
        if (*s == '\'')
            fputc('\'', f);
        if (*s == '\n' || *s == '\r')
            fputc(' ', f);
        else
            fputc(*s, f);
    }
    fputc('\'', f);
}

static void sanitize(const char *s, char *out, size_t n)
{
    size_t j = 0;
    for (; *s && j + 1 < n; s++) {
        char c = *s;
        int ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                 c == '-' || c == '_' || c == '+' || (c == '.' && j > 0);
        if (!ok && (j == 0 || out[j - 1] == '_'))
            continue; /* no leading or repeated '_' */
        out[j++] = ok ? c : '_';
    }
    while (j > 1 && out[j - 1] == '_')
        j--;
    out[j] = 0;
    if (!j)
        copy_str(out, n, "run");
}

static void put_num(FILE *f, double v)
{
    if (isfinite(v))
        fprintf(f, " %.12g", v);
    else
        fputs(" NaN", f);
}

/* ---- iterations.csv --------------------------------------------------- */

/* Splits a CSV line in place (double-quoted fields allowed). Returns the
 * number of fields, or -1 on an unterminated quote. */
static int split_csv(char *line, char **fields, int maxf)
{
    int nf = 0;
    char *p = line;
    for (;;) {
        char *start = p, *w = p;
        if (*p == '"') {
            p++;
            for (;;) {
                if (!*p)
                    return -1;
                if (*p == '"') {
                    if (p[1] == '"') {
                        *w++ = '"';
                        p += 2;
                        continue;
                    }
                    p++;
                    break;
                }
                *w++ = *p++;
            }
            while (*p && *p != ',')
                *w++ = *p++; /* text after the closing quote: keep it */
        } else {
            while (*p && *p != ',')
                p++;
            w = p;
        }
        char sep = *p;
        *w = 0;
        if (nf < maxf)
            fields[nf] = start;
        nf++;
        if (!sep)
            break;
        p++;
    }
    return nf;
}

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    size_t n = strlen(s);
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t'))
        s[--n] = 0;
    return s;
}

/* Empty field: NaN (missing) and returns 0; a number: returns 0; otherwise -1. */
static int parse_field(const char *s, double *v)
{
    if (!*s) {
        *v = NAN;
        return 0;
    }
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end || (errno == ERANGE && fabs(x) > 1))
        return -1;
    *v = isfinite(x) ? x : NAN;
    return 0;
}

enum { C_ITER, C_TIME, C_INEXACT, C_EXACT, C_KREL, C_N };
static const char *col_names[C_N] = {"iter", "time_s", "obj_inexact", "obj_exact", "k_rel_err"};

static int read_csv(const char *path, plot_run *r, ed_err *err)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return ed_errf(err, "%s: cannot read: %s", path, strerror(errno));
    char *line = NULL;
    size_t cap = 0;
    ssize_t len;
    long lineno = 0;
    int col[C_N], nhead = 0, rc = -1;
    char **fields = NULL;
    for (int c = 0; c < C_N; c++)
        col[c] = -1;
    while ((len = getline(&line, &cap, f)) >= 0) {
        lineno++;
        if ((ssize_t)strlen(line) != len) {
            ed_errf(err, "%s:%ld: NUL byte in line (not a text CSV file)", path, lineno);
            goto out;
        }
        while (len && (line[len - 1] == '\n' || line[len - 1] == '\r'))
            line[--len] = 0;
        if (lineno == 1 && (unsigned char)line[0] == 0xEF && (unsigned char)line[1] == 0xBB &&
            (unsigned char)line[2] == 0xBF)
            memmove(line, line + 3, (size_t)len - 2); /* UTF-8 byte order mark */
        if (!*trim(line)) {
            if (lineno == 1) {
                ed_errf(err, "%s:1: empty header line", path);
                goto out;
            }
            continue; /* blank lines between rows are tolerated */
        }
        if (lineno == 1) {
            /* count first, then split into a right-sized array */
            int nf = 1;
            for (const char *p = line; *p; p++)
                nf += *p == ',';
            fields = calloc((size_t)nf + 1, sizeof *fields);
            if (!fields) {
                ed_errf(err, "%s: out of memory", path);
                goto out;
            }
            nhead = split_csv(line, fields, nf + 1);
            if (nhead < 0) {
                ed_errf(err, "%s:1: unterminated quote in the header", path);
                goto out;
            }
            for (int i = 0; i < nhead; i++) {
                const char *name = trim(fields[i]);
                for (int c = 0; c < C_N; c++)
                    if (col[c] < 0 && strcmp(name, col_names[c]) == 0)
                        col[c] = i;
            }
            const char *need[] = {"iter", "time_s"};
            for (int c = 0; c < 2; c++)
                if (col[c] < 0) {
                    ed_errf(err, "%s:1: header has no '%s' column (not an edbench iterations.csv?)",
                            path, need[c]);
                    goto out;
                }
            if (col[C_INEXACT] < 0 && col[C_EXACT] < 0) {
                ed_errf(err, "%s:1: header has neither 'obj_inexact' nor 'obj_exact'", path);
                goto out;
            }
            continue;
        }
        int nf = split_csv(line, fields, nhead);
        if (nf < 0) {
            ed_errf(err, "%s:%ld: unterminated quote", path, lineno);
            goto out;
        }
        if (nf != nhead) {
            ed_errf(err, "%s:%ld: %d fields, but the header has %d", path, lineno, nf, nhead);
            goto out;
        }
        double v[C_N];
        for (int c = 0; c < C_N; c++) {
            v[c] = NAN;
            if (col[c] < 0)
                continue;
            const char *s = trim(fields[col[c]]);
            if (parse_field(s, &v[c])) {
                ed_errf(err, "%s:%ld: column '%s': not a number: '%.40s'", path, lineno,
                        col_names[c], s);
                goto out;
            }
        }
        if (!isfinite(v[C_ITER]) || v[C_ITER] < 0 || v[C_ITER] != floor(v[C_ITER])) {
            ed_errf(err, "%s:%ld: column 'iter': expected an iteration number, got '%.40s'", path,
                    lineno, trim(fields[col[C_ITER]]));
            goto out;
        }
        if (r->n == r->cap) {
            int nc = r->cap ? 2 * r->cap : 256;
            plot_row *nr = realloc(r->rows, sizeof *nr * (size_t)nc);
            if (!nr) {
                ed_errf(err, "%s: out of memory", path);
                goto out;
            }
            r->rows = nr;
            r->cap = nc;
        }
        plot_row *pr = &r->rows[r->n++];
        pr->iter = v[C_ITER];
        pr->time = v[C_TIME];
        pr->inexact = v[C_INEXACT];
        pr->exact = v[C_EXACT];
        pr->krel = v[C_KREL];
        pr->obj = isfinite(pr->inexact) ? pr->inexact : pr->exact;
        pr->mark = 0;
    }
    if (ferror(f)) {
        ed_errf(err, "%s: read error", path);
        goto out;
    }
    if (lineno == 0) {
        ed_errf(err, "%s:1: empty file (no header)", path);
        goto out;
    }
    if (r->n == 0) {
        ed_errf(err, "%s:%ld: no iteration rows after the header", path, lineno + 1);
        goto out;
    }
    rc = 0;
out:
    free(fields);
    free(line);
    fclose(f);
    return rc;
}

/* Markers: every exact objective, except that a run with an exact value on
 * (nearly) every row -- an exact method -- gets about MARKERS_MAX evenly
 * spaced ones plus the last, so the line stays visible. */
static void choose_markers(plot_run *r)
{
    int ne = 0;
    for (int i = 0; i < r->n; i++)
        ne += isfinite(r->rows[i].exact);
    int stride = 1;
    if (ne > MARKERS_MAX && ne * 2 > r->n)
        stride = (ne + MARKERS_MAX - 1) / MARKERS_MAX;
    int k = 0, last = -1;
    for (int i = 0; i < r->n; i++)
        if (isfinite(r->rows[i].exact)) {
            r->rows[i].mark = (k++ % stride) == 0;
            last = i;
        }
    if (last >= 0)
        r->rows[last].mark = 1;
}

/* ---- summary.json / meta.json ----------------------------------------- */

static int read_run(const char *dir, plot_run *r, ed_err *err)
{
    char path[PATHMAX + 32];
    memset(r, 0, sizeof *r);
    r->dir = dir;
    basename_of(dir, r->folder, sizeof r->folder);
    struct stat st;
    if (stat(dir, &st) != 0)
        return ed_errf(err, "%s: no such run folder", dir);
    if (!S_ISDIR(st.st_mode))
        return ed_errf(err, "%s: not a run folder (give the folder, not a file)", dir);
    snprintf(path, sizeof path, "%s/iterations.csv", dir);
    if (access(path, F_OK) != 0)
        return ed_errf(err, "%s: no iterations.csv (not an edbench run folder?)", dir);
    if (read_csv(path, r, err))
        return -1;
    choose_markers(r);

    json_t *sum, *meta;
    snprintf(path, sizeof path, "%s/summary.json", dir);
    if (ed_json_load_object(path, &sum, err) < 0)
        return -1;
    snprintf(path, sizeof path, "%s/meta.json", dir);
    if (ed_json_load_object(path, &meta, err) < 0) {
        json_decref(sum);
        return -1;
    }
    const char *ds = NULL;
    if (meta && json_is_string(json_object_get(meta, "dataset")))
        ds = json_string_value(json_object_get(meta, "dataset"));
    else if (sum && json_is_string(json_object_get(sum, "dataset")))
        ds = json_string_value(json_object_get(sum, "dataset"));
    copy_str(r->dataset, sizeof r->dataset, ds);

    if (ed_run_label(sum, meta, r->label, sizeof r->label))
        copy_str(r->label, sizeof r->label, r->folder);
    json_decref(sum);
    json_decref(meta);
    return 0;
}

/* Equal labels get the folder name added; then data file names are made
 * unique. */
static void unique_labels(plot_run *runs, int n)
{
    char *dup = calloc((size_t)n, 1);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            if (i != j && strcmp(runs[i].label, runs[j].label) == 0)
                dup[i] = 1;
    for (int i = 0; i < n; i++)
        if (dup && dup[i] && strcmp(runs[i].label, runs[i].folder) != 0) {
            size_t l = strlen(runs[i].label);
            snprintf(runs[i].label + l, sizeof runs[i].label - l, " (%s)", runs[i].folder);
        }
    free(dup);
    for (int i = 0; i < n; i++) {
        char base[256];
        sanitize(runs[i].label, base, sizeof base);
        snprintf(runs[i].file, sizeof runs[i].file, "%s.dat", base);
        for (int k = 2;; k++) {
            int clash = 0;
            for (int j = 0; j < i; j++)
                if (strcmp(runs[j].file, runs[i].file) == 0)
                    clash = 1;
            if (!clash)
                break;
            snprintf(runs[i].file, sizeof runs[i].file, "%s-%d.dat", base, k);
        }
    }
}

/* ---- output files ----------------------------------------------------- */

static int write_data(const char *datadir, plot_run *runs, int n, ed_err *err)
{
    char tmp[2 * PATHMAX + 1300];
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", datadir, (long)getpid());
    ed_rm_rf(tmp);
    if (ed_mkdir_p(tmp, err))
        return -1;
    for (int i = 0; i < n; i++) {
        char path[sizeof tmp + 400];
        snprintf(path, sizeof path, "%s/%s", tmp, runs[i].file);
        FILE *f = fopen(path, "w");
        if (!f) {
            ed_errf(err, "%s: cannot write: %s", path, strerror(errno));
            ed_rm_rf(tmp);
            return -1;
        }
        fprintf(f, "# edbench plot: run %s, label %s\n", runs[i].dir, runs[i].label);
        fprintf(f, "# obj: obj_inexact, else obj_exact; mark 1: drawn as a marker; NaN: missing\n");
        fprintf(f, "# iter time_s obj obj_inexact obj_exact mark k_rel_err\n");
        for (int k = 0; k < runs[i].n; k++) {
            const plot_row *r = &runs[i].rows[k];
            fprintf(f, "%.0f", r->iter);
            put_num(f, r->time);
            put_num(f, r->obj);
            put_num(f, r->inexact);
            put_num(f, r->exact);
            fprintf(f, " %d", r->mark);
            put_num(f, r->krel);
            fputc('\n', f);
        }
        int bad = ferror(f);
        if (fclose(f) || bad) {
            ed_errf(err, "%s: write failed", path);
            ed_rm_rf(tmp);
            return -1;
        }
    }
    if (ed_commit_dir(tmp, datadir, 1, err)) {
        ed_rm_rf(tmp);
        return -1;
    }
    return 0;
}

static const char *colours[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                "#E69F00", "#56B4E9", "#000000", "#999933"};
#define NCOLOURS (int)(sizeof colours / sizeof colours[0])

typedef struct {
    int term;      /* TERM_* */
    int png_cairo; /* png: pngcairo (else libgd png) */
    int panels;    /* 1: time, 2: iter, 3: both */
    int logy;
    const char *title;
    const char *outname;  /* FILE's basename */
    const char *dataname; /* the .data folder's basename */
} plot_cfg;

static void write_panel(FILE *f, const plot_cfg *c, const plot_run *runs, int n, int xtime, int key)
{
    fprintf(f, "set xlabel '%s'\n", xtime ? "time (s)" : "iteration");
    fprintf(f, key ? "set key top right opaque box\n" : "unset key\n");
    int xc = xtime ? 2 : 1;
    fputs("plot \\\n", f);
    for (int i = 0; i < n; i++) {
        const char *col = colours[i % NCOLOURS];
        char path[700];
        snprintf(path, sizeof path, "%s/%s", c->dataname, runs[i].file);
        fputs("  ", f);
        gp_quote(f, path);
        fprintf(f, " using %d:3 with lines lw 2 lc rgb '%s' title ", xc, col);
        gp_quote(f, runs[i].label);
        fputs(" noenhanced, \\\n  '' using ", f);
        fprintf(f, "%d:($6 > 0 ? $5 : NaN) with points pt 7 ps 0.8 lc rgb '%s' notitle, \\\n", xc,
                col);
    }
    fputs("  keyentry with points pt 7 ps 0.8 lc rgb 'gray40' title 'exact objective'\n", f);
}

static int write_script(const char *gppath, const plot_cfg *c, const plot_run *runs, int n,
                        ed_err *err)
{
    ed_atomic_file af;
    if (ed_atomic_open(&af, gppath, err))
        return -1;
    FILE *f = af.f;
    int two = c->panels == 3;
    fprintf(f,
            "# edbench plot: objective against time and iteration (cf. the paper's Fig. 6).\n"
            "# Run from this folder: gnuplot %s  (or gnuplot -e \"outfile='X'\" ...)\n"
            "# Lines: the inexact objective of each run; points: its exact objective.\n",
            strrchr(gppath, '/') ? strrchr(gppath, '/') + 1 : gppath);
    fputs("if (!exists('outfile')) outfile = ", f);
    gp_quote(f, c->outname);
    fputc('\n', f);
    switch (c->term) {
    case TERM_PNG:
        if (c->png_cairo)
            fprintf(f, "set terminal pngcairo size %d,560 enhanced font 'Sans,11'\n",
                    two ? 1400 : 760);
        else
            fprintf(f, "set terminal png size %d,560 enhanced\n", two ? 1400 : 760);
        break;
    case TERM_PDF:
        fprintf(f, "set terminal pdfcairo size %s,4.2in enhanced font 'Sans,9'\n",
                two ? "11in" : "6in");
        break;
    default:
        fprintf(f, "set terminal svg size %d,560 enhanced font 'Sans,11' background '#ffffff'\n",
                two ? 1400 : 760);
    }
    fputs("set output outfile\n", f);
    fputs("set grid\nset ylabel 'objective'\n", f);
    if (c->logy)
        fputs("set logscale y\nset format y '10^{%L}'\n", f);
    else
        fputs("unset logscale y\nset format y '%g'\n", f);
    fputs("set xrange [0:*]\n", f);
    if (two) {
        fputs("set multiplot layout 1,2", f);
        if (c->title && *c->title) {
            fputs(" title ", f);
            gp_quote(f, c->title);
            fputs(" noenhanced", f);
        }
        fputc('\n', f);
    } else if (c->title && *c->title) {
        fputs("set title ", f);
        gp_quote(f, c->title);
        fputs(" noenhanced\n", f);
    }
    if (c->panels & 1)
        write_panel(f, c, runs, n, 1, 1);
    if (c->panels & 2)
        write_panel(f, c, runs, n, 0, !two);
    if (two)
        fputs("unset multiplot\n", f);
    fputs("set output\n", f);
    return ed_atomic_commit(&af, err);
}

/* ---- running gnuplot -------------------------------------------------- */

/* Runs argv with stdout and stderr to outfd (stdin from /dev/null), in cwd.
 * Returns the exit status, 127 if it could not be started, -1 on fork failure. */
static int tmp_log(char *path, size_t n)
{
    const char *t = getenv("TMPDIR");
    snprintf(path, n, "%s/edbench-plot-XXXXXX", t && *t ? t : "/tmp");
    return mkstemp(path);
}

static char *slurp_fd(int fd)
{
    off_t end = lseek(fd, 0, SEEK_END);
    if (end < 0)
        end = 0;
    if (end > 1 << 20)
        end = 1 << 20;
    char *buf = malloc((size_t)end + 1);
    if (!buf)
        return NULL;
    ssize_t got = pread(fd, buf, (size_t)end, 0);
    buf[got > 0 ? got : 0] = 0;
    return buf;
}

/* Does this gnuplot list the terminal name? -1: gnuplot did not run. */
static int has_terminal(const char *gp, const char *name)
{
    char log[PATHMAX];
    int fd = tmp_log(log, sizeof log);
    if (fd < 0)
        return -1;
    char *argv[] = {(char *)gp, "-e", "set terminal", NULL};
    int st = ed_spawn_wait(argv, NULL, fd);
    char *txt = slurp_fd(fd);
    close(fd);
    remove(log);
    if (st != 0 || !txt) {
        free(txt);
        return -1;
    }
    int found = 0;
    size_t ln = strlen(name);
    for (char *p = txt; (p = strstr(p, name)); p += ln) {
        int left = p == txt || p[-1] == ' ' || p[-1] == '\n' || p[-1] == '\t';
        int right = p[ln] == ' ' || p[ln] == '\n' || p[ln] == '\t' || p[ln] == 0;
        if (left && right) {
            found = 1;
            break;
        }
    }
    free(txt);
    return found;
}

/* The last non-blank line of text (gnuplot's error message), in buf. */
static void last_line(const char *txt, char *buf, size_t n)
{
    buf[0] = 0;
    const char *end = txt + strlen(txt);
    while (end > txt && (end[-1] == '\n' || end[-1] == ' ' || end[-1] == '\r'))
        end--;
    const char *s = end;
    while (s > txt && s[-1] != '\n')
        s--;
    size_t len = (size_t)(end - s);
    if (len >= n)
        len = n - 1;
    memcpy(buf, s, len);
    buf[len] = 0;
    while (*buf == ' ')
        memmove(buf, buf + 1, strlen(buf));
}

static int gnuplot_usable(const char *gp)
{
    if (!gp || !*gp)
        return 0;
    size_t n = strlen(gp);
    if (n >= 9 && strcmp(gp + n - 9, "-NOTFOUND") == 0)
        return 0;
    return access(gp, X_OK) == 0;
}

/* ---- the command ------------------------------------------------------ */

int cmd_plot(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "plot"};
    const char *out = NULL, *title = NULL, *xs = NULL;
    int logy = -1; /* -1: the default */
    const char **dirs = calloc((size_t)argc + 1, sizeof *dirs);
    int ndirs = 0;
    if (!dirs)
        ed_die("plot: out of memory");
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            help();
            free(dirs);
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "-o", &out) || ed_arg_str(&a, "--title", &title) ||
            ed_arg_str(&a, "--x", &xs) || ed_arg_onoff(&a, "--log", &logy))
            continue;
        if (argv[a.i][0] != '-' && argv[a.i][0]) {
            dirs[ndirs++] = argv[a.i++];
            continue;
        }
        ed_arg_unknown(&a);
    }
    if (!ndirs)
        ed_die("plot: give at least one run folder (see 'edbench plot --help')");
    if (!out)
        ed_die("plot: -o FILE.png|pdf|svg is required");
    plot_cfg cfg = {0};
    cfg.panels = 3;
    cfg.logy = 1;
    cfg.title = title;
    if (xs) {
        if (strcmp(xs, "time") == 0)
            cfg.panels = 1;
        else if (strcmp(xs, "iter") == 0)
            cfg.panels = 2;
        else if (strcmp(xs, "both") == 0)
            cfg.panels = 3;
        else
            ed_die("plot: --x expects time, iter or both, got '%s'", xs);
    }
    if (logy >= 0)
        cfg.logy = logy;

    /* FILE: directory, basename, extension */
    char outname[1024], outdir[PATHMAX], stem[1024];
    if (strlen(out) >= PATHMAX - 64)
        ed_die("plot: %s: path too long", out);
    basename_of(out, outname, sizeof outname);
    {
        const char *sl = strrchr(out, '/');
        if (sl) {
            size_t l = (size_t)(sl - out);
            memcpy(outdir, out, l ? l : 1);
            outdir[l ? l : 1] = 0;
        } else
            strcpy(outdir, ".");
    }
    const char *dot = strrchr(outname, '.');
    if (!dot || dot == outname)
        ed_die("plot: -o %s: no file extension (use .png, .pdf or .svg)", out);
    char ext[16];
    copy_str(ext, sizeof ext, dot + 1);
    for (char *p = ext; *p; p++)
        if (*p >= 'A' && *p <= 'Z')
            *p = (char)(*p - 'A' + 'a');
    if (strcmp(ext, "png") == 0)
        cfg.term = TERM_PNG;
    else if (strcmp(ext, "pdf") == 0)
        cfg.term = TERM_PDF;
    else if (strcmp(ext, "svg") == 0)
        cfg.term = TERM_SVG;
    else
        ed_die("plot: -o %s: unknown extension '.%s' (use .png, .pdf or .svg)", out, dot + 1);
    snprintf(stem, sizeof stem, "%.*s", (int)(dot - outname), outname);
    char gppath[PATHMAX + 1100], datadir[PATHMAX + 1100], dataname[1100];
    snprintf(gppath, sizeof gppath, "%s/%s.gp", outdir, stem);
    snprintf(datadir, sizeof datadir, "%s/%s.data", outdir, stem);
    snprintf(dataname, sizeof dataname, "%s.data", stem);
    cfg.outname = outname;
    cfg.dataname = dataname;

    ed_err err = {{0}};
    int rc = 1;
    char *log = NULL;
    plot_run *runs = calloc((size_t)ndirs, sizeof *runs);
    if (!runs)
        ed_die("plot: out of memory");
    for (int i = 0; i < ndirs; i++)
        if (read_run(dirs[i], &runs[i], &err))
            goto fail;
    unique_labels(runs, ndirs);
    if (!title) {
        /* default title: the dataset, when every run names the same one */
        int same = runs[0].dataset[0] != 0;
        for (int i = 1; i < ndirs; i++)
            if (strcmp(runs[i].dataset, runs[0].dataset) != 0)
                same = 0;
        static char tbuf[PATHMAX + 16];
        if (same) {
            snprintf(tbuf, sizeof tbuf, "dataset %s", runs[0].dataset);
            cfg.title = tbuf;
        }
    }

    if (ed_mkdir_p(outdir, &err) || write_data(datadir, runs, ndirs, &err))
        goto fail;

    const char *gp = ed_gnuplot_path();
    if (!gnuplot_usable(gp)) {
        cfg.png_cairo = 1;
        if (write_script(gppath, &cfg, runs, ndirs, &err))
            goto fail;
        ed_errf(&err,
                "gnuplot not found ('%s'; reconfigure with gnuplot installed or set "
                "EDBENCH_GNUPLOT); wrote %s and %s/ -- run: cd %s && gnuplot %s.gp",
                gp ? gp : "", gppath, datadir, outdir, stem);
        goto fail;
    }
    if (cfg.term == TERM_PNG) {
        int h = has_terminal(gp, "pngcairo");
        if (h < 0) {
            cfg.png_cairo = 1;
            if (write_script(gppath, &cfg, runs, ndirs, &err) == 0)
                ed_errf(&err,
                        "%s: could not run gnuplot (gnuplot -e 'set terminal' failed); wrote %s "
                        "and %s/",
                        gp, gppath, datadir);
            goto fail;
        }
        cfg.png_cairo = h;
        if (!h && has_terminal(gp, "png") != 1) {
            ed_errf(&err, "%s: this gnuplot has neither the pngcairo nor the png terminal", gp);
            goto fail;
        }
    } else {
        const char *tn = cfg.term == TERM_PDF ? "pdfcairo" : "svg";
        int h = has_terminal(gp, tn);
        if (h != 1) {
            if (write_script(gppath, &cfg, runs, ndirs, &err) == 0) {
                if (h < 0)
                    ed_errf(&err,
                            "%s: could not run gnuplot (gnuplot -e 'set terminal' failed); wrote "
                            "%s and %s/",
                            gp, gppath, datadir);
                else
                    ed_errf(&err, "%s: this gnuplot has no %s terminal; wrote %s and %s/", gp, tn,
                            gppath, datadir);
            }
            goto fail;
        }
    }
    if (write_script(gppath, &cfg, runs, ndirs, &err))
        goto fail;

    /* plot to a temporary name in the same folder, then rename */
    char tmpname[1100], tmppath[PATHMAX + 1200], expr[2400], gpname[1100];
    snprintf(tmpname, sizeof tmpname, ".%s.tmp.%ld", outname, (long)getpid());
    snprintf(tmppath, sizeof tmppath, "%s/%s", outdir, tmpname);
    snprintf(gpname, sizeof gpname, "%s.gp", stem);
    {
        size_t j = 0;
        j += (size_t)snprintf(expr, sizeof expr, "outfile='");
        for (const char *p = tmpname; *p && j + 4 < sizeof expr; p++) {
            if (*p == '\'')
                expr[j++] = '\'';
            expr[j++] = *p;
        }
        expr[j++] = '\'';
        expr[j] = 0;
    }
    char logpath[PATHMAX];
    int fd = tmp_log(logpath, sizeof logpath);
    if (fd < 0) {
        ed_errf(&err, "cannot create a temporary file for gnuplot's messages: %s", strerror(errno));
        goto fail;
    }
    char *gargv[] = {(char *)gp, "-e", expr, gpname, NULL};
    int st = ed_spawn_wait(gargv, outdir, fd);
    log = slurp_fd(fd);
    close(fd);
    remove(logpath);
    struct stat sb;
    int made = stat(tmppath, &sb) == 0 && sb.st_size > 0;
    if (st != 0 || !made) {
        char last[600];
        last_line(log ? log : "", last, sizeof last);
        remove(tmppath);
        if (st == 127 || st == 126)
            ed_errf(&err, "%s: cannot run gnuplot; wrote %s and %s/", gp, gppath, datadir);
        else
            ed_errf(&err, "gnuplot failed on %s (%s%d)%s%s", gppath,
                    st == 0 ? "no output, status " : "status ", st, last[0] ? ": " : "", last);
        goto fail;
    }
    if (log && *log && ed_log_level >= 2)
        fprintf(stderr, "%s", log);
    if (rename(tmppath, out) != 0) {
        ed_errf(&err, "%s: cannot rename into place: %s", out, strerror(errno));
        remove(tmppath);
        goto fail;
    }
    ed_log(1, "plot: wrote %s (%d run%s; script %s, data %s/)", out, ndirs, ndirs == 1 ? "" : "s",
           gppath, datadir);
    rc = 0;
fail:
    if (rc)
        fprintf(stderr, "edbench: plot: %s\n", err.msg);
    free(log);
    for (int i = 0; i < ndirs; i++)
        free(runs[i].rows);
    free(runs);
    free(dirs);
    return rc;
}
