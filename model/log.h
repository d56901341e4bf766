/* Progress and diagnostics on stderr. Level 0: errors only, 1: progress
 * (default), 2: details of inner solves. */
#ifndef ED_LOG_H
#define ED_LOG_H

extern int ed_log_level;

void ed_log(int level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Wall-clock seconds (monotonic). */
double ed_now(void);

#endif
