#include "comm.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef EDBENCH_HAVE_MPI
#include <mpi.h>

/* The PMPI_ entry points: Ipopt's sequential MUMPS (libdmumps_seq) exports
 * a dummy MPI_* library of its own, which would otherwise take these calls. */

static int started;

int ed_comm_init(int *argc, char ***argv)
{
    int inited = 0;
    PMPI_Initialized(&inited);
    /* only when launched by mpirun: a plain run stays a plain process */
    if (!inited && (getenv("OMPI_COMM_WORLD_SIZE") || getenv("PMI_SIZE"))) {
        PMPI_Init(argc, argv);
        started = 1;
    }
    return 0;
}

void ed_comm_finalize(void)
{
    if (started) {
        PMPI_Finalize();
        started = 0;
    }
}

int ed_comm_rank(void)
{
    int r = 0;
    if (started)
        PMPI_Comm_rank(MPI_COMM_WORLD, &r);
    return r;
}

int ed_comm_size(void)
{
    int s = 1;
    if (started)
        PMPI_Comm_size(MPI_COMM_WORLD, &s);
    return s;
}

void ed_comm_sum(double *v, int n)
{
    if (started && ed_comm_size() > 1 && n > 0)
        PMPI_Allreduce(MPI_IN_PLACE, v, n, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
}

int ed_comm_agree(int rc, ed_err *err)
{
    if (!started || ed_comm_size() == 1)
        return rc;
    int me = ed_comm_rank(), size = ed_comm_size();
    int first = rc ? me : size, grc;
    PMPI_Allreduce(&rc, &grc, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    if (grc == 0)
        return 0;
    int who;
    PMPI_Allreduce(&first, &who, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    char msg[sizeof err->msg];
    memset(msg, 0, sizeof msg);
    if (me == who && err) {
        int l = snprintf(msg, sizeof msg, "rank %d: ", me);
        strncat(msg, err->msg, sizeof msg - (size_t)l - 1);
    }
    PMPI_Bcast(msg, (int)sizeof msg, MPI_CHAR, who, MPI_COMM_WORLD);
    if (err)
        snprintf(err->msg, sizeof err->msg, "%s", msg);
    return grc;
}

void ed_comm_abort(int code)
{
    if (started)
        PMPI_Abort(MPI_COMM_WORLD, code);
    exit(code);
}

int ed_comm_have_mpi(void)
{
    return 1;
}

#else

int ed_comm_init(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

void ed_comm_finalize(void)
{
}

int ed_comm_rank(void)
{
    return 0;
}

int ed_comm_size(void)
{
    return 1;
}

void ed_comm_sum(double *v, int n)
{
    (void)v;
    (void)n;
}

int ed_comm_agree(int rc, ed_err *err)
{
    (void)err;
    return rc;
}

void ed_comm_abort(int code)
{
    exit(code);
}

int ed_comm_have_mpi(void)
{
    return 0;
}

#endif
