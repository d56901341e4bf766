#include "gnuplot_run.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

int ed_spawn_wait(char *const argv[], const char *cwd, int outfd)
{
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid < 0)
        return -1;
    if (pid == 0) {
        int in = open("/dev/null", O_RDONLY);
        if (in >= 0)
            dup2(in, 0);
        dup2(outfd, 1);
        dup2(outfd, 2);
        if (cwd && chdir(cwd) != 0)
            _exit(126);
        execv(argv[0], argv);
        _exit(127);
    }
    int st;
    while (waitpid(pid, &st, 0) < 0)
        if (errno != EINTR)
            return -1;
    if (WIFEXITED(st))
        return WEXITSTATUS(st);
    return 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
}

const char *ed_gnuplot_path(void)
{
    const char *e = getenv("EDBENCH_GNUPLOT");
    if (e)
        return e;
    return EDBENCH_GNUPLOT;
}

int ed_gnuplot_script(const char *dir, const char *script)
{
    int fd = open("/dev/null", O_WRONLY);
    if (fd < 0)
        return -1;
    char *argv[] = {(char *)ed_gnuplot_path(), (char *)script, NULL};
    int st = ed_spawn_wait(argv, dir, fd);
    close(fd);
    return st;
}
