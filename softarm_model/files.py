"""
User files in, outputs out: bounded YAML reading, and outputs written whole or not at all.

Reading: ``read_yaml`` opens only regular files (never blocking on a FIFO or a device),
refuses files over ``MAX_YAML_BYTES``, YAML aliases (the "billion laughs") and nesting
deeper than ``MAX_YAML_DEPTH``, each with a one-line ValueError.

Writing: every output is built under a temporary name beside it (``.partial-NAME-*``),
flushed to disk and renamed into place (``atomic_path``). While it is built, the writer
holds a lock (flock) on the partial; one that nobody holds is left by a dead run and is
removed (logged) by the next writer of the same output (``remove_stale_partials``).
"""
import contextlib
import fcntl
import logging
import os
import shutil
import stat
import tempfile

import yaml

MAX_YAML_BYTES = 4 * 1024 * 1024
MAX_YAML_DEPTH = 64
PARTIAL = '.partial-'
OUTPUT_MARKER = '# softarm-output:'
MARKER_LINE = f'{OUTPUT_MARKER} written by softarm_model (calibrate --force may replace it)\n'
LOG = logging.getLogger('softarm_model')


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader without aliases and with a depth limit (no memory or stack blow-up)."""

    def compose_node(self, parent, index):
        """Compose one node; refuse an alias and nesting beyond ``MAX_YAML_DEPTH``."""
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f'YAML aliases (*name) are not accepted (line '
                                 f'{mark.line + 1})')
        self._depth = getattr(self, '_depth', 0) + 1
        if self._depth > MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f'nested deeper than {MAX_YAML_DEPTH} levels (line '
                                 f'{mark.line + 1})')
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _one_line(err):
    return ' '.join(str(err).split())


def load_yaml_text(text, what):
    """Return the YAML document ``text`` (aliases and deep nesting refused: ValueError)."""
    try:
        return yaml.load(text, Loader=_BoundedLoader)    # noqa: S506 (a SafeLoader)
    except RecursionError:
        raise ValueError(f'{what} is nested too deeply') from None
    except yaml.YAMLError as err:
        raise ValueError(f'{what} is not valid YAML: {_one_line(err)}') from None


def _head(path, what, size):
    """Return the first ``size`` bytes of the regular file ``path`` (else ValueError)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)     # a FIFO must not block
    except OSError as err:
        raise ValueError(f'cannot read {what}: {err.strerror}') from None
    with os.fdopen(fd, 'rb') as stream:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError(f'{what} is not a regular file')
        return stream.read(size)


def read_regular(path, what, limit=MAX_YAML_BYTES):
    """Return the text of the regular file ``path``; anything else is a one-line ValueError."""
    data = _head(path, what, limit + 1)
    if len(data) > limit:
        raise ValueError(f'{what} is larger than {limit // 1024} KiB')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ValueError(f'{what} is not UTF-8 text (byte {err.start})') from None


def read_yaml(path, what):
    """Return the YAML document of the user file ``path`` (``what`` names it in errors)."""
    return load_yaml_text(read_regular(path, what), what)


def written_here(path):
    """Return True if ``path`` is empty or a YAML file this tool wrote (``OUTPUT_MARKER``)."""
    try:
        head = _head(path, path, 65536)
    except ValueError:
        return False
    for line in head.splitlines():
        if not line.startswith(b'#'):
            break
        if line.startswith(OUTPUT_MARKER.encode()):
            return True
    return not head


def unwritable(path, directory=False):
    """Return why an output may not replace ``path`` (in a bag, a device, ...), or ''."""
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isfile(os.path.join(parent, 'metadata.yaml')):
        return f'is inside the bag {parent}'
    if os.path.lexists(path) and not (os.path.isdir if directory else os.path.isfile)(path):
        return f'exists and is not a {"directory" if directory else "regular file"}'
    return ''


def _held(path):
    """Return True if a live process holds the lock of the partial ``path``."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)


def _remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        os.remove(path)


def remove_stale_partials(directory, prefix=PARTIAL):
    """Remove the entries ``prefix*`` of ``directory`` that no live process holds; log each."""
    try:
        names = sorted(os.listdir(directory or '.'))
    except OSError:
        return
    for name in names:
        path = os.path.join(directory, name)
        if name.startswith(prefix) and not os.path.islink(path) and not _held(path):
            _remove(path)
            LOG.warning(f'removed {path}: a partial output of a run that did not finish')


def _fsync(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def sync_tree(path):
    """Flush the file ``path``, or every file under the directory ``path``, to disk."""
    for root, _, files in os.walk(path):
        for entry in files:
            _fsync(os.path.join(root, entry))
    _fsync(path)


def replace_path(new, target):
    """Rename ``new`` onto ``target``; an old directory there is swapped out, then removed."""
    if os.path.isdir(target) and not os.path.islink(target):
        parent, name = os.path.split(os.path.abspath(target))
        trash = tempfile.mkdtemp(prefix=f'{PARTIAL}{name}-old-', dir=parent)
        os.replace(target, os.path.join(trash, 'old'))
        os.replace(new, target)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.replace(new, target)


@contextlib.contextmanager
def atomic_path(path, directory=False):
    """
    Yield a temporary path beside ``path`` to write; on success it replaces ``path``.

    ``directory``: the temporary path is a new directory (a bag). A target inside a bag
    or of another kind (a device, ...) is refused; stale partials of the same output are
    removed first; the partial is locked while it is built, flushed to disk and renamed
    into place; on any error it is removed.
    """
    if unwritable(path, directory):
        raise ValueError(f'{path} {unwritable(path, directory)}: not writing there')
    parent, name = os.path.split(os.path.abspath(path))
    remove_stale_partials(parent, f'{PARTIAL}{name}-')
    if directory:
        tmp = tempfile.mkdtemp(prefix=f'{PARTIAL}{name}-', dir=parent)
    else:
        fd, tmp = tempfile.mkstemp(prefix=f'{PARTIAL}{name}-', dir=parent)
        os.close(fd)
    os.chmod(tmp, (0o777 if directory else 0o666) & ~_umask())    # as open() would make it
    lock = os.open(tmp, os.O_RDONLY)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield tmp
        except OSError as err:          # a full disk: say which output
            if err.filename is None:
                raise OSError(err.errno, f'cannot write {path}: {err.strerror}') from None
            raise
        sync_tree(tmp)
        replace_path(tmp, path)
        _fsync(parent)
    finally:
        os.close(lock)
        _remove(tmp)


def write_atomic(path, text):
    """Write ``text`` (str or bytes) to ``path`` all or nothing."""
    data = text.encode('utf-8') if isinstance(text, str) else text
    with atomic_path(path) as tmp:
        with open(tmp, 'wb') as stream:
            stream.write(data)
