"""
Output directories that are never half written: a lock, a temporary directory, a rename.

``check_output`` is the one output-path check of every command that writes: never inside
a bag, never onto a device, a FIFO or a directory (``check_replace``: ``--force`` replaces
only an empty file or one this tool wrote, recognised by its ``# softarm-output:`` line).
``OutputDir`` takes an exclusive lock on ``--out`` (a second run on the same directory is
refused with a clear message), removes the partials a dead run left there, lets the
command write into a temporary directory beside the outputs, and moves the new files into
place at the end with SIGINT held off, so a Ctrl-C or a crash leaves the old outputs or a
complete set of new ones (docs/reliability.md).
"""
import errno
import fcntl
import os
import shutil
import signal
import tempfile

from softarm_model.commands.common import CommandError
from softarm_model.files import OUTPUT_MARKER, PARTIAL, read_yaml, remove_stale_partials, \
    replace_path, sync_tree, unwritable, written_here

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


def _enclosing_bag(real, bags):
    """Return the bag (one of ``bags``, or a folder with metadata.yaml) holding ``real``."""
    for bag in bags:
        root = os.path.realpath(bag)
        if os.path.isdir(bag) and (real == root or real.startswith(root + os.sep)):
            return bag
    probe = os.path.dirname(real)
    while probe != os.path.dirname(probe):
        if os.path.isfile(os.path.join(probe, 'metadata.yaml')):
            return probe
        probe = os.path.dirname(probe)
    return None


def check_output(out, bags=(), directory=True, option='--out', bag_out=False):
    """
    Raise CommandError unless ``out`` may be written: the one output-path check.

    Refused: an output that is (or lies inside) one of the input ``bags`` or any bag
    folder, or that exists as something else than a regular file (``directory`` False)
    or a directory (a device, a FIFO, ...). ``bag_out``: ``out`` is a bag this command
    writes; an old bag there is replaced only if this tool wrote it (softarm.* data).
    """
    real = os.path.realpath(out)
    bag = _enclosing_bag(real, bags)
    if bag is not None:
        raise CommandError(f'{option} {out} is inside the bag {bag}: choose a path outside '
                           f'it (a bag is never written to)')
    if directory and os.path.isdir(real) and _is_bag(real) and not (bag_out and _ours(real)):
        whose = ' softarm did not write' if bag_out else ''
        raise CommandError(f'{option} {out} is a bag{whose}: choose another directory')
    if unwritable(real, directory):
        raise CommandError(f'{option} {out} {unwritable(real, directory)}: not writing there')


def _ours(bag):
    """Return True if the bag directory ``bag`` was written by this tool (softarm.* data)."""
    try:
        info = read_yaml(os.path.join(bag, 'metadata.yaml'), bag)['rosbag2_bagfile_information']
        return any(str(key).startswith('softarm.') for key in info.get('custom_data') or {})
    except (ValueError, TypeError, KeyError, AttributeError):
        return False


def check_replace(path, force, bags=(), option='--out'):
    """Raise CommandError unless the file ``path`` is new, or ``force`` and it is ours."""
    check_output(path, bags, directory=False, option=option)
    if not os.path.exists(path):
        return
    if not force:
        raise CommandError(f'{path} exists; pass --force to overwrite it')
    if not written_here(path):
        raise CommandError(f'{option} {path} was not written by softarm (no '
                           f'"{OUTPUT_MARKER}" line): --force replaces only its own '
                           f'outputs or an empty file')


class OutputDir:
    """Context manager: the locked output directory and the temporary one to write in."""

    def __init__(self, out, bags=(), command='softarm'):
        """Check ``out`` against ``bags``; nothing is created until ``__enter__``."""
        check_output(out, bags)
        self.out = out
        self.command = command
        self.tmp = None
        self._lock = self._tmp_lock = None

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
        remove_stale_partials(self.out)     # we hold the lock: no live run is writing here
        self.tmp = tempfile.mkdtemp(prefix=PARTIAL, dir=self.out)
        self._tmp_lock = os.open(self.tmp, os.O_RDONLY)
        fcntl.flock(self._tmp_lock, fcntl.LOCK_EX)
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
        sync_tree(self.tmp)
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for name in sorted(os.listdir(self.tmp), key=lambda n: n == 'replay.json'):
                replace_path(os.path.join(self.tmp, name), os.path.join(self.out, name))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def __exit__(self, kind, value, traceback):
        """Drop the temporary directory (what is left of it) and release the lock."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            os.close(self._tmp_lock)
        if self._lock is not None:
            self._lock.close()
        return False
