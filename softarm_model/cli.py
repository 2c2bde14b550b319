"""The ``softarm`` command: a thin shell that dispatches to ``softarm_model.commands``."""
import argparse
import importlib
import sys

# Subcommand name -> module in softarm_model.commands with add_arguments(parser) and run(args).
SUBCOMMANDS = ('solve', 'replay', 'discover', 'calibrate', 'simulate')


class CommandError(Exception):
    """A user-facing failure: printed to stderr without a traceback, exit code 1."""


def build_parser():
    """Return the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(prog='softarm', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f'softarm_model.commands.{name}')
        except ModuleNotFoundError as err:
            if err.name != f'softarm_model.commands.{name}':
                raise
            continue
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
