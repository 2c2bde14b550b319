"""Errors shared by the command line and the ROS shell (below both: neither imports up)."""


class CommandError(Exception):
    """A user-facing failure: printed to stderr without a traceback, exit code 1."""
