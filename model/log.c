#include "log.h"

#include <stdarg.h>
#include <stdio.h>
#include <time.h>

int ed_log_level = 1;

void ed_log(int level, const char *fmt, ...)
{
    if (level > ed_log_level)
        return;
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
}

double ed_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
