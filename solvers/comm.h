/* Samples across MPI ranks (optional). Each rank owns the samples j with
 * j % size == rank; k, the step decisions, the watchdog and the
 * regularization are replicated, and every sum over samples goes through
 * ed_comm_sum so that all ranks take the same decisions. Without MPI (or
 * with one rank) every call is a no-op. */
#ifndef ED_COMM_H
#define ED_COMM_H

#include "err.h"

/* Initializes MPI if the program was started by mpirun (safe to call once
 * in any case); returns 0. */
int ed_comm_init(int *argc, char ***argv);
void ed_comm_finalize(void);
int ed_comm_rank(void);
int ed_comm_size(void);
/* In-place sum over ranks. */
void ed_comm_sum(double *v, int n);
/* Agreement on failure: returns the lowest rc over ranks (rc is 0 or
 * negative). If any rank failed, every rank's err receives the message of
 * the lowest failing rank, prefixed with that rank's number. */
int ed_comm_agree(int rc, ed_err *err);
/* Aborts every rank after rank 0 printed msg (for errors outside the
 * collective flow). */
void ed_comm_abort(int code) __attribute__((noreturn));
/* 1 if built with MPI. */
int ed_comm_have_mpi(void);

#endif
