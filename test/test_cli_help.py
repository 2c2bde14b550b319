"""`softarm --help` and each subcommand's help: plain text, defaults shown, exit 0."""
import re
import subprocess
import sys

from softarm_model.cli import build_parser, SUBCOMMANDS


def _help(*args):
    proc = subprocess.run([sys.executable, '-m', 'softarm_model.cli', *args, '--help'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_top_level_help_lists_every_command_in_plain_text():
    """Every subcommand is listed with its summary; no reST markup."""
    out = _help()
    assert out.startswith('usage: softarm')
    for name in SUBCOMMANDS:
        assert name in out
    assert 'play' in out and 'softarm COMMAND --help' in out
    assert not re.search(r'``|:(class|func|mod):|\.\. ', out)


def _sub_help(name):
    """Return a subcommand's help text, formatted in this process."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == 'command')
    return sub.choices[name].format_help()


def test_subcommand_help_shows_defaults():
    """Defaults appear once each (ArgumentDefaultsHelpFormatter), never 'default: None'."""
    assert _help('play').startswith('usage: softarm play')
    for name in SUBCOMMANDS:
        out = _sub_help(name)
        assert '``' not in out and 'default: None' not in out and 'default: False' not in out
        assert not re.search(r'\(default: [^)]*\)\s*\(default:', out)
    flat = ' '.join(_sub_help('play').split())
    assert '(default: 1.0)' in flat and '(default: 10.0)' in flat
    assert '(default: out/replay)' in ' '.join(_sub_help('replay').split())
    assert '(default: 0.0)' in ' '.join(_sub_help('simulate').split())


def test_top_level_help_imports_no_subcommand_and_no_numerics():
    """`softarm --help` loads neither a subcommand nor numpy or numba (the slow imports)."""
    code = ('import sys, contextlib, io\n'
            'from softarm_model import cli\n'
            'with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n'
            '    cli.main(["--help"])\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("numpy", "numba") or '
            'm.startswith("softarm_model.commands.")))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.strip() == '[]'
