#include "fault_inject.h"

#include <stdlib.h>
#include <string.h>

#include "log.h"

#define FAULT_MAX 64

static int n_fault = -1; /* -1: the variable not read yet */
static long fault_at[FAULT_MAX];
static long trial_count;

static void read_faults(void)
{
    n_fault = 0;
    const char *s = getenv("EDBENCH_FAULT_NAN_TRIALS");
    while (s && *s && n_fault < FAULT_MAX) {
        char *end;
        long v = strtol(s, &end, 10);
        if (end == s || v < 1 || (*end && *end != ',')) {
            ed_log(0,
                   "warning: EDBENCH_FAULT_NAN_TRIALS: '%s' is not a list of positive "
                   "integers; ignored from there",
                   s);
            break;
        }
        fault_at[n_fault++] = v;
        s = *end ? end + 1 : end;
    }
    if (n_fault == FAULT_MAX && s && *s)
        ed_log(0, "warning: EDBENCH_FAULT_NAN_TRIALS: only the first %d trials are used",
               FAULT_MAX);
    if (n_fault)
        ed_log(0,
               "warning: EDBENCH_FAULT_NAN_TRIALS is set: %d trial forward(s) will fail "
               "on purpose",
               n_fault);
}

int ed_fault_trial_nan(void)
{
    if (n_fault < 0)
        read_faults();
    if (n_fault == 0)
        return 0;
    trial_count++;
    for (int i = 0; i < n_fault; i++)
        if (fault_at[i] == trial_count) {
            ed_log(1, "  injected fault: trial forward %ld reports NaN", trial_count);
            return 1;
        }
    return 0;
}
