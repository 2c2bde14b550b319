"""
Output directories that are never half written: a lock, a temporary directory, a rename.

``OutputDir`` refuses an ``--out`` that is (or lies inside) a bag, takes an exclusive lock
(a second run on the same directory is refused with a clear message), lets the command
write into a temporary directory beside the outputs, and moves the new files into place
at the end with SIGINT held off, so a Ctrl-C or a crash leaves the old outputs or a
complete set of new ones (docs/reliability.md).
"""
import errno
import fcntl
import os
import shutil
import signal
import tempfile

from softarm_model.commands.common import CommandError

LOCK_NAME = '.softarm.lock'


def _is_bag(path):
    if os.path.isfile(path):
        return path.endswith('.mcap')
    return os.path.isfile(os.path.join(path, 'metadata.yaml')) or \
        any(name.endswith('.mcap') for name in _listdir(path))


def _listdir(path):
    try:
        return os.listdir(path)
    except OSError:
        return []


def refuse_inside_bag(out, bags=()):
    """Raise CommandError if ``out`` is a bag, or is or lies inside one of ``bags``."""
    real = os.path.realpath(out)
    for bag in bags:
        if not os.path.isdir(bag):
            continue                    # a bare .mcap (or nothing): nothing to be inside
        root = os.path.realpath(bag)
        if real == root or real.startswith(root + os.sep):
            raise CommandError(f'--out {out} is inside the bag {bag}: choose a directory '
                               f'outside it (the bag is never written to)')
    if os.path.isdir(real) and _is_bag(real):
        raise CommandError(f'--out {out} is a bag: choose another directory')
    probe = os.path.dirname(real)
    while probe != os.path.dirname(probe):
        if os.path.isfile(os.path.join(probe, 'metadata.yaml')):
            raise CommandError(f'--out {out} is inside the bag {probe}: choose a '
                               f'directory outside it')
        probe = os.path.dirname(probe)


class OutputDir:
    """Context manager: the locked output directory and the temporary one to write in."""

    def __init__(self, out, bags=(), command='softarm'):
        """Check ``out`` against ``bags``; nothing is created until ``__enter__``."""
        refuse_inside_bag(out, bags)
        self.out = out
        self.command = command
        self.tmp = None
        self._lock = None

    def __enter__(self):
        """Create ``out``, take its lock and a fresh temporary directory; return self."""
        try:
            os.makedirs(self.out, exist_ok=True)
        except OSError as err:
            raise CommandError(f'cannot create --out {self.out}: {err.strerror}') from None
        self._lock = open(os.path.join(self.out, LOCK_NAME), 'a+', encoding='utf-8')
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            self._lock.close()
            self._lock = None
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise CommandError(f'another {self.command} is writing to {self.out}; wait '
                                   f'for it to finish or choose another --out') from None
            raise
        self.tmp = tempfile.mkdtemp(prefix='.partial-', dir=self.out)
        return self

    def path(self, *parts):
        """Return where a file is written now (inside the temporary directory)."""
        return os.path.join(self.tmp, *parts)

    def final(self, path):
        """Return where ``path`` (under the temporary directory) ends up."""
        if isinstance(path, str) and path.startswith(self.tmp):
            return os.path.join(self.out, os.path.relpath(path, self.tmp))
        return path

    def commit(self):
        """Move every new entry into ``out``, replacing old ones, with SIGINT held off."""
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for name in sorted(os.listdir(self.tmp), key=lambda n: n == 'replay.json'):
                target = os.path.join(self.out, name)
                if os.path.isdir(target) and not os.path.islink(target):
                    trash = tempfile.mkdtemp(prefix='.old-', dir=self.out)
                    os.replace(target, os.path.join(trash, name))
                    os.replace(os.path.join(self.tmp, name), target)
                    shutil.rmtree(trash, ignore_errors=True)
                else:
                    os.replace(os.path.join(self.tmp, name), target)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def __exit__(self, kind, value, traceback):
        """Drop the temporary directory (what is left of it) and release the lock."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
        if self._lock is not None:
            self._lock.close()
        return False
