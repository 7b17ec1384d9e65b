"""Exceptions whose message is meant for the user (shown without a traceback)."""


class UserError(Exception):
    """An input the user can fix: the message names the file, line, row or id."""


#: exit codes of the command line (README, "Exit codes"): 0 every point ran and every cell has an
#: optimal point; 1 a comparison found something worse (harness compare, bench --baseline);
#: 2 a user error (a file, key or flag named in one line), nothing run; 3 results incomplete:
#: a point failed, a cell has no optimal point, or a scenario produced nothing
EXIT_OK, EXIT_WORSE, EXIT_USER_ERROR, EXIT_INCOMPLETE = 0, 1, 2, 3
