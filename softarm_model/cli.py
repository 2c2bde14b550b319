"""The ``softarm`` command: the soft-arm model on tensions, bags and a live shape_node."""
# A thin shell that dispatches to softarm_model.commands. Only the chosen subcommand's
# module is imported (numpy, numba and scipy take seconds): `softarm --help` reads the
# summaries from the modules' source.
import argparse
import ast
import importlib
import importlib.util
import logging
import signal
import sys


def _interrupted(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # a second Ctrl-C: no death by SIGINT
    print('softarm: interrupted', file=sys.stderr)
    sys.exit(130)


# Ctrl-C while the commands (numpy, numba, ...) load: a message, not a traceback.
signal.signal(signal.SIGINT, _interrupted)

from softarm_model.console import quiet_when_stdout_closes  # noqa: E402
from softarm_model.errors import CommandError  # noqa: E402

# softarm_model.commands.NAME has add_arguments(parser) and run(args).
SUBCOMMANDS = ('solve', 'replay', 'discover', 'calibrate', 'simulate', 'inverse', 'workspace',
               'play')
OWN_PROGRESS = ('replay',)      # draws its own progress bar (tqdm); the others get Progress


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each default, except None, False and those the help text already gives."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or 'default' in (action.help or ''):
            return action.help
        return super()._get_help_string(action)


def plain(text):
    """Return a docstring line as plain text (no reST markup)."""
    return text.replace('``', '')


def summary(name):
    """Return the first docstring line of subcommand ``name``, read without importing it."""
    spec = importlib.util.find_spec(f'softarm_model.commands.{name}')
    with open(spec.origin, encoding='utf-8') as stream:
        doc = ast.get_docstring(ast.parse(stream.read())) or name
    return plain(doc.strip().splitlines()[0])


def chosen(argv):
    """Return the subcommand named in ``argv`` (its first word that is one), or None."""
    return next((word for word in argv if word in SUBCOMMANDS), None)


def build_parser(only=None):
    """
    Return the argument parser with every subcommand.

    ``only``: the one subcommand whose module is imported and whose options are added; the
    others are listed by name and summary (None: all of them in full).
    """
    parser = argparse.ArgumentParser(prog='softarm', description=plain(__doc__.splitlines()[0]),
                                     formatter_class=HelpFormatter,
                                     epilog='softarm COMMAND --help gives the options of one '
                                            'command.')
    sub = parser.add_subparsers(dest='command', required=True)
    for name in SUBCOMMANDS:
        doc = summary(name)
        command = sub.add_parser(name, help=doc, description=doc, formatter_class=HelpFormatter)
        if only is not None and name != only:
            continue
        module = importlib.import_module(f'softarm_model.commands.{name}')
        module.add_arguments(command)
        if '--quiet' not in command._option_string_actions:
            command.add_argument('--quiet', action='store_true',
                                 help='no progress line on stderr (there is none either when '
                                      'stderr is not a terminal)')
        command.set_defaults(run=module.run, parser=command)
    return parser


def main(argv=None):
    """Run ``softarm`` and return its exit code (``argv`` None: the console script)."""
    if argv is not None:
        return _main(argv)
    try:
        return quiet_when_stdout_closes(_main, None)
    except KeyboardInterrupt:           # a Ctrl-C just after the command was done
        print('softarm: interrupted', file=sys.stderr)
        return 130
    finally:
        # The exit code is decided: a late Ctrl-C (during interpreter shutdown) must not
        # turn it into death by SIGINT.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        sys.stdout.flush()
        sys.stderr.flush()


class _StderrLog(logging.Handler):
    """Package log records as ``softarm CMD: message`` lines on the current stderr."""

    def emit(self, record):
        """Print one record."""
        print(self.format(record), file=sys.stderr)


def _log_to_stderr(command):
    logger = logging.getLogger('softarm_model')
    logger.handlers = [_StderrLog()]
    logger.handlers[0].setFormatter(logging.Formatter(f'softarm {command}: %(message)s'))
    logger.propagate = False


def _main(argv):
    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(only=chosen(argv) or '').parse_args(argv)
    from softarm_model.commands.common import check_finite, Progress
    _log_to_stderr(args.command)
    try:
        check_finite(args.parser, args)
        with Progress(args.command, quiet=args.quiet, draw=args.command not in OWN_PROGRESS):
            return int(args.run(args) or 0)
    except BrokenPipeError:         # stdout's reader went away: main ends quietly
        raise
    except (CommandError, ValueError, OSError) as err:
        message = ' '.join(line.strip() for line in str(err).splitlines() if line.strip())
        print(f'softarm {args.command}: error: {message}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'softarm {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
