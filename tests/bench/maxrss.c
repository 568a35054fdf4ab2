#define _DEFAULT_SOURCE
/*
 * maxrss.c — run a command and print its peak resident set (kB) on stderr
 * as "maxrss_kb N".  Needed because Linux carries ru_maxrss across exec:
 * a child started from a large process (Python) reports the parent's pages
 * as its own.  This launcher is small (about 1 MB), so the figure is the
 * command's own peak (or this launcher's, whichever is larger).
 * usage: maxrss CMD [ARGS...]   exit status: the command's
 */
#include <stdio.h>
#include <sys/resource.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

int main(int argc, char **argv)
{
    struct rusage ru;
    int status;
    pid_t pid;
    if (argc < 2) { fprintf(stderr, "usage: maxrss CMD [ARGS...]\n"); return 2; }
    pid = fork();
    if (pid < 0) { perror("maxrss: fork"); return 127; }
    if (pid == 0) { execvp(argv[1], argv + 1); perror("maxrss: exec"); _exit(127); }
    if (wait4(pid, &status, 0, &ru) < 0) { perror("maxrss: wait4"); return 127; }
    fprintf(stderr, "maxrss_kb %ld\n", ru.ru_maxrss);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}
