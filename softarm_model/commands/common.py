"""Helpers shared by subcommands: the user-facing error, the params option and JSON output."""
import json
import math

import numpy as np

from softarm_model.model import ArmParams, load_params


class CommandError(Exception):
    """A user-facing failure: printed to stderr without a traceback, exit code 1."""


def add_params_argument(parser):
    """Add ``--params FILE`` (a ROS 2 params YAML; default: the paper's module)."""
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 params YAML (default: the seed paper I-Support module)')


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
