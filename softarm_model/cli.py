"""The ``softarm`` command: a thin shell that dispatches to ``softarm_model.commands``."""
import argparse
import sys

from softarm_model.commands import (calibrate, discover, inverse, replay, simulate, solve,
                                    workspace)
from softarm_model.commands.common import CommandError

# Each module has add_arguments(parser) and run(args); the subcommand is the module's name.
SUBCOMMANDS = (solve, replay, discover, calibrate, simulate, inverse, workspace)


def build_parser():
    """Return the argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog='softarm', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    for module in SUBCOMMANDS:
        name = module.__name__.rsplit('.', 1)[1]
        doc = (module.__doc__ or name).strip().splitlines()[0]
        command = sub.add_parser(name, help=doc, description=doc)
        module.add_arguments(command)
        command.set_defaults(run=module.run)
    return parser


def main(argv=None):
    """Run ``softarm`` and return its exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (CommandError, ValueError, OSError) as err:
        print(f'softarm {args.command}: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'softarm {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
