"""Helpers shared by subcommands: the user-facing error, the params option and JSON output."""
import json
import math
import sys
import time

import numpy as np

from softarm_model.model import ArmParams, load_params


class CommandError(Exception):
    """A user-facing failure: printed to stderr without a traceback, exit code 1."""


def add_params_argument(parser):
    """Add ``--params FILE`` (a ROS 2 params YAML; default: the paper's module)."""
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 params YAML (default: the seed paper I-Support module)')


def params_from(args):
    """Return ArmParams from ``--params``, or the defaults."""
    return load_params(args.params) if args.params else ArmParams()


def to_jsonable(value):
    """Convert numpy values (and non-finite floats, as null) for json.dump."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def dump_json(value, stream, **kwargs):
    """Write ``value`` as JSON (numpy-aware, NaN as null)."""
    json.dump(to_jsonable(value), stream, **kwargs)


class Status:
    """
    A one-line status on stderr, rewritten in place (at most 10 times a second).

    Silent when stderr is not a terminal or with ``quiet``; ``close`` clears the line.
    """

    def __init__(self, quiet=False, stream=None):
        """Write to ``stream`` (default stderr) unless quiet or not a terminal."""
        self.stream = stream or sys.stderr
        self.enabled = not quiet and self.stream.isatty()
        self.last, self.width = 0.0, 0

    def show(self, text, force=False):
        """Replace the status line with ``text``."""
        now = time.monotonic()
        if not self.enabled or (not force and now - self.last < 0.1):
            return
        self.last = now
        self.stream.write('\r' + text.ljust(self.width))
        self.stream.flush()
        self.width = len(text)

    def close(self):
        """Clear the status line."""
        if self.enabled and self.width:
            self.stream.write('\r' + ' ' * self.width + '\r')
            self.stream.flush()
        self.width = 0


def add_quiet_argument(parser):
    """Add ``--quiet`` (no progress line on stderr)."""
    parser.add_argument('--quiet', action='store_true', help='no progress line on stderr')
