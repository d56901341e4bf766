/* Minimal assertion helpers for the C tests: each CHECK prints what failed;
 * check_done() prints "N passed, M failed" and gives the exit status. */
#ifndef ED_TEST_CHECK_H
#define ED_TEST_CHECK_H

#include <math.h>
#include <stdio.h>

static int check_pass_, check_fail_;

#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        if (cond) {                                                                                \
            check_pass_++;                                                                         \
        } else {                                                                                   \
            check_fail_++;                                                                         \
            fprintf(stderr, "%s:%d: check failed: %s: ", __FILE__, __LINE__, #cond);               \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fprintf(stderr, "\n");                                                                 \
        }                                                                                          \
    } while (0)

#define CHECK_CLOSE(a, b, rtol, what)                                                              \
    do {                                                                                           \
        double ca_ = (a), cb_ = (b);                                                               \
        double cs_ = fmax(fabs(ca_), fabs(cb_));                                                   \
        CHECK(fabs(ca_ - cb_) <= (rtol) * (cs_ > 0 ? cs_ : 1.0) && isfinite(ca_) && isfinite(cb_), \
              "%s: %.17g vs %.17g (rel %.3g > %.3g)", what, ca_, cb_,                              \
              cs_ > 0 ? fabs(ca_ - cb_) / cs_ : fabs(ca_ - cb_), (double)(rtol));                  \
    } while (0)

static inline int check_done(void)
{
    printf("%d passed, %d failed\n", check_pass_, check_fail_);
    return check_fail_ ? 1 : (check_pass_ ? 0 : 1);
}

#endif
