"""The ``softarm`` command: a thin shell that dispatches to ``softarm_model.commands``."""
import argparse
import signal
import sys


def _interrupted(signum, frame):
    print('softarm: interrupted', file=sys.stderr)
    sys.exit(130)


# Ctrl-C while the commands (numpy, numba, ...) load: a message, not a traceback.
signal.signal(signal.SIGINT, _interrupted)

from softarm_model.commands import calibrate, discover, replay, simulate, solve  # noqa: E402
from softarm_model.commands.common import CommandError  # noqa: E402

# Each module has add_arguments(parser) and run(args); the subcommand is the module's name.
SUBCOMMANDS = (solve, replay, discover, calibrate, simulate)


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
    signal.signal(signal.SIGINT, signal.default_int_handler)
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (CommandError, ValueError, OSError) as err:
        message = ' '.join(line.strip() for line in str(err).splitlines() if line.strip())
        print(f'softarm {args.command}: error: {message}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'softarm {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
