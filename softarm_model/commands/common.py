"""Helpers shared by subcommands: the user-facing error, the params option and JSON output."""
import json
import math
import shutil
import sys
import threading
import time

import numpy as np

from softarm_model.errors import CommandError  # noqa: F401 -- the commands' error, here too
from softarm_model.model import ArmParams, load_params, MODEL_PARAMETER_NAMES, \
    read_ros_parameters


def finite_float(text):
    """Parse a float option (argparse type); ``check_finite`` refuses nan and inf after."""
    return float(text)


def check_finite(parser, args):
    """Raise CommandError naming the first ``finite_float`` option of ``parser`` not finite."""
    for action in parser._actions:
        value = getattr(args, action.dest, None) if action.type is finite_float else None
        for number in value if isinstance(value, list) else [value]:
            if number is not None and not math.isfinite(number):
                raise CommandError(f'{action.option_strings[0]} must be a finite number, '
                                   f'got {number}')


def add_params_argument(parser):
    """Add ``--params FILE`` (a ROS 2 params YAML; default: the paper's module)."""
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 params YAML (default: the seed paper I-Support module)')


def add_bag_arguments(parser, command):
    """Add the bag, ``--params``, ``--out DIR`` (default out/COMMAND), ``--salvage``, plots."""
    parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a .mcap file')
    add_params_argument(parser)
    parser.add_argument('--out', metavar='DIR', default=f'out/{command}',
                        help=f'output directory (default: out/{command})')
    parser.add_argument('--salvage', action='store_true',
                        help='use the readable part of a truncated or corrupt bag')
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG plots')


def node_extras(path):
    """Return the non-model keys (node keys) of the params file ``path``, kept in an update."""
    if not path:
        return {}
    return {k: v for k, v in read_ros_parameters(path).items()
            if k not in MODEL_PARAMETER_NAMES and not k.startswith(
                ('tendons.', 'body.', 'marker_points.'))}


def params_from(args):
    """Return ArmParams from ``--params``, or the defaults (a bad file: ValueError)."""
    try:
        return load_params(args.params) if args.params else ArmParams()
    except TypeError as err:        # a value of the wrong shape deep in the schema
        raise ValueError(f'{args.params}: {err}') from None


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


def json_text(value, **kwargs):
    """Return ``value`` as JSON text (numpy-aware, NaN as null)."""
    return json.dumps(to_jsonable(value), **kwargs)


class _Clearing:
    """A stream that clears the status line before anything else is written to it."""

    def __init__(self, stream, progress):
        self._stream, self._progress = stream, progress

    def write(self, text):
        self._progress.clear()
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


class _NotATerminal(_Clearing):
    """stderr for --quiet: writes pass, but progress bars see no terminal."""

    def isatty(self):
        return False


class Progress:
    """
    One status line on stderr: the command, its stage and the elapsed time.

    Drawn by a thread every 0.5 s once the command has run ``after_s``; silent when stderr
    is not a terminal or with ``quiet``. While it is shown, anything printed to stdout or
    stderr first clears it. ``stage(text)`` (module level) sets the stage.
    """

    current = None

    def __init__(self, label, quiet=False, draw=True, after_s=2.0):
        """Prepare the line for command ``label`` (``draw`` False: the command draws its own)."""
        self.label, self.after_s, self.text = label, after_s, ''
        self.stream = sys.stderr
        self.enabled = draw and not quiet and self.stream.isatty()
        self.quiet = quiet
        self.width = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = None
        self.saved = None

    def __enter__(self):
        """Start the thread; route stdout and stderr through the clearing streams."""
        self.saved = sys.stdout, sys.stderr
        wrap = _NotATerminal if self.quiet else _Clearing
        sys.stdout, sys.stderr = _Clearing(sys.stdout, self), wrap(sys.stderr, self)
        Progress.current = self
        if self.enabled:
            self.started = time.monotonic()
            self.thread = threading.Thread(target=self._draw, daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        """Stop drawing, clear the line, restore the streams."""
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
        self.clear()
        sys.stdout, sys.stderr = self.saved
        Progress.current = None
        return False

    def _draw(self):
        while not self.stop.wait(0.5):
            elapsed = time.monotonic() - self.started
            if elapsed < self.after_s:
                continue
            line = f'softarm {self.label}: {self.text or "working"} ({elapsed:.0f} s)'
            line = line[:max(20, shutil.get_terminal_size().columns - 1)]
            with self.lock:
                self.stream.write('\r' + line.ljust(self.width))
                self.stream.flush()
                self.width = len(line)

    def clear(self):
        """Remove the status line (it is drawn again at the next tick)."""
        with self.lock:
            if self.width:
                self.stream.write('\r' + ' ' * self.width + '\r')
                self.stream.flush()
                self.width = 0


def stage(text):
    """Set the stage shown by the running command's progress line (no-op without one)."""
    if Progress.current is not None:
        Progress.current.text = text
