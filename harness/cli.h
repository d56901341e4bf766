/* Command-line helpers shared by the edbench subcommands. Each subcommand
 * parses its own options with these, so that every unknown option or bad
 * value ends in one clear line and exit status 2. */
#ifndef ED_CLI_H
#define ED_CLI_H

typedef struct {
    int argc;
    char **argv;
    int i;
    const char *cmd; /* subcommand name, for messages */
} ed_args;

/* 1 if argv[i] equals name (and advances), else 0. */
int ed_arg_flag(ed_args *a, const char *name);
/* If argv[i] is name, stores the next argument in *val and returns 1;
 * exits with an error if the value is missing. */
int ed_arg_str(ed_args *a, const char *name, const char **val);
int ed_arg_int(ed_args *a, const char *name, int *val, int minv, int maxv);
int ed_arg_double(ed_args *a, const char *name, double *val, double minv, double maxv);
int ed_arg_ulong(ed_args *a, const char *name, unsigned long *val);
/* If argv[i] is name, takes the next argument, "on" or "off", as *val = 1
 * or 0 and returns 1; exits with an error on any other value. */
int ed_arg_onoff(ed_args *a, const char *name, int *val);
/* If argv[i] is name, sets *flag = 1 and returns 1 (advances). */
int ed_arg_set(ed_args *a, const char *name, int *flag);
/* Takes argv[i] as the positional argument when it is not an option and
 * *slot is still empty; returns 1 if consumed. */
int ed_arg_positional(ed_args *a, const char **slot);
/* Handles -v/-q (log level); returns 1 if consumed. */
int ed_arg_common(ed_args *a);
/* Exits: unknown option, or a stray positional argument. */
void ed_arg_unknown(ed_args *a) __attribute__((noreturn));
void ed_die(const char *fmt, ...) __attribute__((noreturn, format(printf, 1, 2)));

/* Subcommands. */
int cmd_generate(int argc, char **argv);
int cmd_info(int argc, char **argv);
int cmd_simulate(int argc, char **argv);
int cmd_gradcheck(int argc, char **argv);
int cmd_fit(int argc, char **argv);
int cmd_plot(int argc, char **argv);
int cmd_diagnose(int argc, char **argv);
int cmd_loop(int argc, char **argv);
int cmd_bench_gpu(int argc, char **argv);
int cmd_compare(int argc, char **argv);

#endif
