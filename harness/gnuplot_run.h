/* Running gnuplot (and other helpers) as a child process. */
#ifndef ED_GNUPLOT_RUN_H
#define ED_GNUPLOT_RUN_H

/* Runs argv[0] (a path) with stdin from /dev/null and stdout and stderr to
 * outfd, in cwd if non-NULL; returns its exit status, 128 + the signal, or
 * -1 if it could not be started. */
int ed_spawn_wait(char *const argv[], const char *cwd, int outfd);

/* The gnuplot to run: $EDBENCH_GNUPLOT, else the one found at build time. */
const char *ed_gnuplot_path(void);

/* Runs gnuplot on the script file (a name in dir) in dir, its output
 * discarded; returns its exit status (0: drawn). */
int ed_gnuplot_script(const char *dir, const char *script);

#endif
