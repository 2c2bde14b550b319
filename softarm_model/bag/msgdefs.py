"""
ROS 2 message definitions read from the installed ``.msg`` files (no ROS imports).

One source for three things a rosbag2 MCAP needs: the fields (for the CDR codec), the
``ros2msg`` schema text with its dependencies (as rosbag2 Jazzy writes it) and the
``RIHS01`` type hash (from the ``.json`` installed beside each ``.msg``).
"""
from collections import namedtuple
import functools
import json
import os
import re
import sys

# Primitive .msg types -> struct format character (strings are handled apart).
PRIMITIVES = {'bool': '?', 'byte': 'B', 'char': 'B', 'int8': 'b', 'uint8': 'B',
              'int16': 'h', 'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q',
              'uint64': 'Q', 'float32': 'f', 'float64': 'd', 'string': None, 'wstring': None}

# ``array`` is None for a scalar, -1 for a sequence (bounded or not), n for a fixed array;
# ``default`` is the .msg default of a numeric scalar (``float64 w 1``), else None.
Field = namedtuple('Field', 'name type array default')

_CONSTANT = re.compile(r'^\S+\s+\w+\s*=')
_TYPE = re.compile(r'^(?P<base>[A-Za-z][\w/]*)(?:<=\d+)?(?P<array>\[(?:<=)?(?P<n>\d*)\])?$')


def _share_dirs():
    """Install prefixes to search: AMENT_PREFIX_PATH entries, then this interpreter's."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [os.path.join(p, 'share') for p in prefixes + [sys.prefix]]


def split_name(msgtype):
    """Return (package, name) of ``pkg/msg/Name`` or ``pkg/Name``."""
    parts = msgtype.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'not a message type name: {msgtype!r}')


def _installed(msgtype, suffix):
    package, name = split_name(msgtype)
    for share in _share_dirs():
        path = os.path.join(share, package, 'msg', name + suffix)
        if os.path.isfile(path):
            return path
    raise ValueError(f'message definition {package}/msg/{name}{suffix} is not installed '
                     f'(searched {", ".join(_share_dirs())})')


@functools.lru_cache(maxsize=None)
def msg_text(msgtype):
    """Return the raw text of the installed ``.msg`` file, comments included."""
    with open(_installed(msgtype, '.msg'), encoding='utf-8') as stream:
        return stream.read()


def _resolve(base, package):
    if base in PRIMITIVES:
        return base
    if '/' in base:
        pkg, name = split_name(base)
        return f'{pkg}/msg/{name}'
    return f'{package}/msg/{base}'


@functools.lru_cache(maxsize=None)
def fields(msgtype):
    """Return the fields of ``msgtype`` as a tuple of ``Field`` (constants are skipped)."""
    package, _ = split_name(msgtype)
    out = []
    for line in msg_text(msgtype).splitlines():
        code = line.split('#', 1)[0].strip()
        if not code or _CONSTANT.match(code):
            continue
        type_token, name, *rest = code.split()
        match = _TYPE.match(type_token)
        if match is None:
            raise ValueError(f'{msgtype}: cannot parse field type {type_token!r}')
        array = None
        if match['array']:
            array = int(match['n']) if match['n'] and '<=' not in match['array'] else -1
        kind = _resolve(match['base'], package)
        default = None
        if rest and array is None and PRIMITIVES.get(kind) not in (None, '?'):
            default = float(rest[0]) if PRIMITIVES[kind] in 'fd' else int(rest[0])
        out.append(Field(name, kind, array, default))
    return tuple(out)


def _dependencies(msgtype):
    """Non-primitive field types, as rosbag2 lists them: ``pkg/Name``, sorted, unique."""
    return sorted({'/'.join(split_name(f.type)) for f in fields(msgtype)
                   if f.type not in PRIMITIVES})


@functools.lru_cache(maxsize=None)
def schema_text(msgtype):
    """
    Return the ``ros2msg`` schema data of ``msgtype`` as rosbag2 Jazzy writes it.

    The root .msg text, then each dependency not yet seen, depth first in sorted order,
    each after a line of 80 ``=`` and ``MSG: pkg/Name``.
    """
    seen = set()

    def append(name):
        text = msg_text(name)
        for dep in _dependencies(name):
            if dep not in seen:
                seen.add(dep)
                text += '\n' + '=' * 80 + '\nMSG: ' + dep + '\n' + append(dep)
        return text

    return append(msgtype)


@functools.lru_cache(maxsize=None)
def type_hash(msgtype):
    """Return the ``RIHS01_...`` type description hash of ``msgtype``."""
    package, name = split_name(msgtype)
    with open(_installed(msgtype, '.json'), encoding='utf-8') as stream:
        hashes = json.load(stream)['type_hashes']
    full = f'{package}/msg/{name}'
    for entry in hashes:
        if entry['type_name'] == full:
            return entry['hash_string']
    raise ValueError(f'no type hash for {full} in its .json description')
