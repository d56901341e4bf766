/* Fault injection for the tests of the NaN recovery paths.
 *
 * EDBENCH_FAULT_NAN_TRIALS="N[,M...]" makes the Nth, Mth, ... trial forward
 * of the process (fs_forward_trial, counted from 1) report a non-finite
 * objective, as a diverged or inverted forward does. Real NaNs come from a
 * forward that diverges, which no small test problem does on demand; the
 * hook lets the tests reach each recovery path deterministically. Unset (the
 * default), it costs one branch per trial forward. sqp-ipopt runs no trial
 * forwards, so it never fires there. Under MPI each rank counts its own
 * trials, which stay in step (every trial ends in a collective sum), so
 * every rank needs the same value (mpirun -x EDBENCH_FAULT_NAN_TRIALS). */
#ifndef ED_FAULT_INJECT_H
#define ED_FAULT_INJECT_H

/* Counts one trial forward; returns 1 when this one is to fail. */
int ed_fault_trial_nan(void);

#endif
