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


_STOPS = []          # the stop signals received


def _exit_0(signum, frame):
    _STOPS.append(signum)
    sys.exit(0)


def _interrupt(signum, frame):
    _STOPS.append(signum)
    raise KeyboardInterrupt


def exit_0_on_sigterm():
    """Make SIGTERM a clean stop (SystemExit(0) in the main thread); return the old handler."""
    return signal.signal(signal.SIGTERM, _exit_0)


def stop_on_signals():
    """
    Make SIGTERM and SIGINT clean stops that are remembered; return the old handlers.

    The exception a handler raises can surface as another one: inside a call from C++ into
    Python (rclpy taking a message), pybind11 reports it as a RuntimeError. ``stopped()``
    tells that a stop was asked all the same.
    """
    return (signal.signal(signal.SIGTERM, _exit_0), signal.signal(signal.SIGINT, _interrupt))


def stopped():
    """Return True once SIGTERM or SIGINT reached a handler of ``stop_on_signals``."""
    return bool(_STOPS)
