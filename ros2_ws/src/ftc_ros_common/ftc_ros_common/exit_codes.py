"""Exit codes of every user-facing script and console entry point (README, "Exit codes").

One convention, so that a shell script or CI job can tell a mistake of the caller from a run that
went wrong and from a graph it could not reach:

- EXIT_OK (0): done, and the run (if any) met its verdict.
- EXIT_RUN_FAILED (1): the command was valid but the run failed: a node exited with an error, the
  plant diverged, the run ended before its planned duration, the loop degraded beyond the stated
  threshold, or a bag was damaged and data was lost.
- EXIT_USAGE (2): bad arguments or bad input (unknown scenario, invalid file, unreadable bag,
  refused request); nothing was run or changed. argparse uses 2 as well.
- EXIT_UNREACHABLE (3): the graph or one of its services could not be reached in time.
- EXIT_INTERRUPTED (130): stopped by SIGINT (Ctrl-C), as a shell reports it.
"""
EXIT_OK = 0
EXIT_RUN_FAILED = 1
EXIT_USAGE = 2
EXIT_UNREACHABLE = 3
EXIT_INTERRUPTED = 130
