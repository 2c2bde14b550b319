"""The console scripts' end of stdout: a reader that goes away (``| head``) is no error."""
import os
import signal
import sys

CLOSED_EXIT = 1     # what Python itself exits with on EPIPE (docs: signal, SIGPIPE note)


def quiet_when_stdout_closes(function, *args):
    """
    Return ``function(*args)``, its output flushed; CLOSED_EXIT if stdout's reader left.

    A BrokenPipeError, raised while the function writes or at the flush (also after a
    SystemExit, as argparse's --help raises), ends it without a traceback: stdout is pointed
    at /dev/null so that the interpreter's last flush at exit has nowhere to fail.
    """
    try:
        try:
            return function(*args)
        finally:
            sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return CLOSED_EXIT


def _exit_0(signum, frame):
    sys.exit(0)


def exit_0_on_sigterm():
    """Make SIGTERM a clean stop (SystemExit(0) in the main thread); return the old handler."""
    return signal.signal(signal.SIGTERM, _exit_0)
