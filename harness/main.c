/* edbench: elastic parameter optimization harness. */
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli.h"
#include "comm.h"
#include "run_files.h"

static const char *usage =
    "usage: edbench COMMAND [options]\n"
    "\n"
    "commands:\n"
    "  generate NAME -o DIR   make a synthetic dataset (teddy, skull, cube)\n"
    "  info DIR [--json]      sizes of a dataset\n"
    "  simulate DIR           exact forward solve of every sample, marker mismatch\n"
    "  gradcheck DIR          Taylor test of the adjoint gradient\n"
    "  fit DIR --method M -o RUN  fit the parameters (see 'edbench fit --help')\n"
    "  plot RUN... -o FILE.png|pdf|svg  convergence figure (objective vs time and iteration)\n"
    "  compare REF RUN...     distance of each fit's final k from REF's (the paper's Fig. 4)\n"
    "  diagnose RUN           read a fit's residual: which effect does the model lack?\n"
    "  loop DIR --method M -o OUT  fit, diagnose, add the effect, refit (docs/effects.md)\n"
    "  bench-gpu DIR -o FILE.csv   time the GPU inner solvers per memory layout\n"
    "\n"
    "'edbench COMMAND --help' describes each command's options.\n"
    "Common options: -v (details of inner solves), -vv (also each inner solve, per sample),\n"
    "-q (errors only).\n";

static int run_command(const char *c, int argc, char **argv);

int main(int argc, char **argv)
{
    /* OpenMP workers that busy-wait between the many short parallel loops
     * steal the cores that CHOLMOD and the other samples need (measured 10x
     * slower Chebyshev iterations on 2 cores). libgomp reads its policy
     * before main, so set it and start again, once. */
    char self[4096];
    ssize_t sl = readlink("/proc/self/exe", self, sizeof self - 1);
    self[sl > 0 ? sl : 0] = 0;
    /* (not when started through the dynamic loader, whose argv differs) */
    if (!getenv("OMP_WAIT_POLICY") && sl > 0 && !strstr(self, "ld-linux")) {
        setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
        execv(self, argv);
        /* if exec is impossible, carry on with the default policy */
    }
    /* One level of parallelism: samples in parallel, or the tets of one
     * sample, never both. CHOLMOD's supernodal loops ask for threads of
     * their own; nested in a sample loop, libgomp made a new team for every
     * factorization (some 4000 thread creations per outer iteration on the
     * 1000-tet teddy, half the CPU time in the kernel). */
    omp_set_max_active_levels(1);
    if (argc < 2 || strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0) {
        fputs(usage, argc < 2 ? stderr : stdout);
        return argc < 2 ? 2 : 0;
    }
    if (strcmp(argv[1], "--version") == 0) {
        printf("edbench %s\n", ed_git_commit());
        return 0;
    }
    ed_comm_init(&argc, &argv);
    const char *c = argv[1];
    int rc = run_command(c, argc, argv);
    ed_comm_finalize();
    return rc;
}

static int run_command(const char *c, int argc, char **argv)
{
    if (strcmp(c, "generate") == 0)
        return cmd_generate(argc - 1, argv + 1);
    if (strcmp(c, "info") == 0)
        return cmd_info(argc - 1, argv + 1);
    if (strcmp(c, "simulate") == 0)
        return cmd_simulate(argc - 1, argv + 1);
    if (strcmp(c, "plot") == 0)
        return cmd_plot(argc - 1, argv + 1);
    if (strcmp(c, "fit") == 0)
        return cmd_fit(argc - 1, argv + 1);
    if (strcmp(c, "diagnose") == 0)
        return cmd_diagnose(argc - 1, argv + 1);
    if (strcmp(c, "loop") == 0)
        return cmd_loop(argc - 1, argv + 1);
    if (strcmp(c, "gradcheck") == 0)
        return cmd_gradcheck(argc - 1, argv + 1);
    if (strcmp(c, "compare") == 0)
        return cmd_compare(argc - 1, argv + 1);
    if (strcmp(c, "bench-gpu") == 0)
        return cmd_bench_gpu(argc - 1, argv + 1);
    fprintf(stderr, "edbench: unknown command '%s' (see 'edbench --help')\n", c);
    return 2;
}
