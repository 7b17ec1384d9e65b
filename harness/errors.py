"""Exceptions whose message is meant for the user (shown without a traceback)."""


class UserError(Exception):
    """An input the user can fix: the message names the file, line, row or id."""
