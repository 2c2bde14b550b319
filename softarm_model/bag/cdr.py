"""
CDR (XCDR1, as ROS 2 Jazzy's Fast DDS writes it) for messages defined by ``.msg`` files.

Exact bytes: the encapsulation header, zero padding for alignment (relative to the end of
the header), nothing after the last field. Messages are nested dicts keyed by field name;
numeric sequences are lists or arrays.

Bulk paths for bag I/O work by offsets: one message is walked to learn where each numeric
field sits (its *layout*); messages with the same structure (string and sequence bytes)
share that layout, so whole columns are read or written with numpy at once.
"""
from collections import namedtuple
import struct
import threading

import numpy as np

from softarm_model.bag.msgdefs import fields, PRIMITIVES

ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_ENCAPSULATIONS = {b'\x00\x01': '<', b'\x00\x00': '>'}
MAX_TRAILING = 16   # bytes after the last field a reader tolerates (rclpy leaves some)

# One numeric leaf: byte offset in the message, struct format, element count.
Leaf = namedtuple('Leaf', 'offset fmt count')
# Messages of one structure: indices into the input, the first message decoded, the numeric
# columns {path: array}, or the reason none of them decodes.
Group = namedtuple('Group', 'index template columns error')


class _Layout:
    """Where a message's numeric fields sit, and which bytes carry its structure."""

    def __init__(self):
        self.leaves = {}     # path -> [Leaf, ...] (several inside sequences of structs)
        self.shapes = {}     # path -> (in_sequence, is_array)
        self.spans = [(0, 4)]  # structural byte ranges: header, string and sequence bytes

    def leaf(self, path, leaf, in_sequence, is_array):
        self.leaves.setdefault(path, []).append(leaf)
        self.shapes[path] = (in_sequence, is_array)


def _size(fmt):
    return struct.calcsize(fmt)


def _join(path, name):
    return f'{path}.{name}' if path else name


class _Writer:
    def __init__(self):
        self.buf = bytearray(ENCAPSULATION_LE)
        self.layout = _Layout()

    def align(self, n):
        self.buf += bytes(-(len(self.buf) - 4) % n)

    def numbers(self, fmt, values):
        if values:
            self.align(_size(fmt))
        offset = len(self.buf)
        self.buf += struct.pack(f'<{len(values)}{fmt}', *values)
        return offset

    def count(self, n):
        self.align(4)
        self.layout.spans.append((len(self.buf), len(self.buf) + 4))
        self.buf += struct.pack('<I', n)

    def string(self, text):
        raw = text.encode('utf-8') + b'\0'
        self.align(4)
        start = len(self.buf)
        self.buf += struct.pack('<I', len(raw)) + raw
        self.layout.spans.append((start, len(self.buf)))

    def message(self, msgtype, value, path='', in_sequence=False):
        for f in fields(msgtype):
            name = _join(path, f.name)
            item = value.get(f.name) if isinstance(value, dict) else None
            if f.array is None:
                self.scalar(f, item, name, in_sequence)
                continue
            items = [] if item is None else list(item)
            if f.array < 0:
                self.count(len(items))
            elif len(items) != f.array:
                raise ValueError(f'{name} must have {f.array} elements, got {len(items)}')
            fmt = PRIMITIVES.get(f.type)
            if fmt:
                offset = self.numbers(fmt, items)
                self.layout.leaf(name, Leaf(offset, fmt, len(items)), in_sequence, True)
            elif f.type in PRIMITIVES:
                for text in items:
                    self.string(text)
            else:
                for element in items:
                    self.message(f.type, element, name, True)

    def scalar(self, f, item, name, in_sequence):
        fmt = PRIMITIVES.get(f.type, '')
        if fmt:
            value = (f.default or 0) if item is None else item
            offset = self.numbers(fmt, [value])
            self.layout.leaf(name, Leaf(offset, fmt, 1), in_sequence, False)
        elif f.type in PRIMITIVES:
            self.string('' if item is None else item)
        else:
            self.message(f.type, item or {}, name, in_sequence)


def _encode(msgtype, message):
    writer = _Writer()
    writer.message(msgtype, message)
    return bytes(writer.buf), writer.layout


def encode(msgtype, message):
    """Return the exact CDR bytes of ``message`` (a dict; missing fields take defaults)."""
    return _encode(msgtype, message)[0]


class _Reader:
    def __init__(self, data):
        self.data = memoryview(data)
        if len(self.data) < 4 or bytes(self.data[:2]) not in _ENCAPSULATIONS:
            raise ValueError('not CDR data (bad encapsulation header)')
        self.order = _ENCAPSULATIONS[bytes(self.data[:2])]
        self.pos = 4
        self.layout = _Layout()

    def align(self, n):
        self.pos += -(self.pos - 4) % n

    def take(self, n):
        if self.pos + n > len(self.data):
            raise ValueError(f'message ends at byte {len(self.data)}, field needs '
                             f'{self.pos + n}')
        start, self.pos = self.pos, self.pos + n
        return start

    def numbers(self, fmt, n):
        if n:
            self.align(_size(fmt))
        start = self.take(n * _size(fmt))
        return start, list(struct.unpack_from(f'{self.order}{n}{fmt}', self.data, start))

    def count(self):
        self.align(4)
        start = self.take(4)
        self.layout.spans.append((start, start + 4))
        n = struct.unpack_from(f'{self.order}I', self.data, start)[0]
        if n > len(self.data) - self.pos:
            raise ValueError(f'sequence length {n} exceeds the message size')
        return n

    def string(self):
        self.align(4)
        start = self.take(4)
        n = struct.unpack_from(f'{self.order}I', self.data, start)[0]
        if n < 1:
            raise ValueError('string without its terminating NUL')
        text_at = self.take(n)
        self.layout.spans.append((start, self.pos))
        raw = bytes(self.data[text_at:self.pos])
        if raw[-1] != 0:
            raise ValueError('string without its terminating NUL')
        return raw[:-1].decode('utf-8')

    def message(self, msgtype, path='', in_sequence=False):
        out = {}
        for f in fields(msgtype):
            name = _join(path, f.name)
            fmt = PRIMITIVES.get(f.type)
            if f.array is None:
                if fmt:
                    start, (out[f.name],) = self.numbers(fmt, 1)
                    self.layout.leaf(name, Leaf(start, fmt, 1), in_sequence, False)
                elif f.type in PRIMITIVES:
                    out[f.name] = self.string()
                else:
                    out[f.name] = self.message(f.type, name, in_sequence)
                continue
            n = self.count() if f.array < 0 else f.array
            if fmt:
                start, out[f.name] = self.numbers(fmt, n)
                self.layout.leaf(name, Leaf(start, fmt, n), in_sequence, True)
            elif f.type in PRIMITIVES:
                out[f.name] = [self.string() for _ in range(n)]
            else:
                out[f.name] = [self.message(f.type, name, True) for _ in range(n)]
        return out


def _decode(msgtype, data):
    reader = _Reader(data)
    try:
        message = reader.message(msgtype)
    except (struct.error, UnicodeDecodeError) as err:
        raise ValueError(str(err)) from None
    trailing = len(reader.data) - reader.pos
    if trailing > MAX_TRAILING:
        raise ValueError(f'{trailing} bytes after the last field (message size mismatch)')
    return message, reader.layout, reader.order


def decode(msgtype, data):
    """Return the message in ``data`` as a dict; ValueError says why it does not decode."""
    return _decode(msgtype, data)[0]


def padding(msgtype, data):
    """Return the positions of the bytes of ``data`` that belong to no field (alignment)."""
    _, layout, _ = _decode(msgtype, data)
    used = np.zeros(len(data), dtype=bool)
    for start, end in layout.spans:
        used[start:end] = True
    for entries in layout.leaves.values():
        for leaf in entries:
            used[leaf.offset:leaf.offset + _size(leaf.fmt) * leaf.count] = True
    return np.flatnonzero(~used)


def _column_shape(layout, path, k):
    in_sequence, is_array = layout.shapes[path]
    entries = layout.leaves[path]
    shape = (k,) + ((len(entries),) if in_sequence else ())
    return shape + ((entries[0].count,) if is_array and entries else ())


def _gather(rows, layout, order):
    """Numeric columns {path: array (k, ...)} of same-layout message rows (k, L) uint8."""
    k = rows.shape[0]
    columns = {}
    for path, entries in layout.leaves.items():
        parts = []
        for leaf in entries:
            width = _size(leaf.fmt) * leaf.count
            chunk = np.ascontiguousarray(rows[:, leaf.offset:leaf.offset + width])
            parts.append(chunk.view(np.dtype(order + leaf.fmt)).reshape(k, leaf.count))
        stacked = np.stack(parts, axis=1) if parts else np.empty((k, 0, 0))
        columns[path] = stacked.reshape(_column_shape(layout, path, k))
    return columns


def decode_many(msgtype, payloads, max_layouts=16):
    """
    Decode many messages of one type by offsets; return a list of ``Group``.

    Messages whose string and sequence bytes equal those of a decoded message share its
    layout and are read as numpy columns; a message that does not decode is a group of one
    with ``error`` set. After ``max_layouts`` layouts of one size, the rest go one by one.
    """
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    flat = np.frombuffer(b''.join(payloads), dtype=np.uint8)
    groups = []
    for size in np.unique(lengths):
        todo = np.flatnonzero(lengths == size)
        rows = flat[starts[todo, None] + np.arange(size)]
        layouts = 0
        while todo.size:
            first = bytes(rows[0])
            try:
                template, layout, order = _decode(msgtype, first)
            except ValueError as err:
                groups.append(Group(todo[:1], None, {}, str(err)))
                todo, rows = todo[1:], rows[1:]
                continue
            layouts += 1
            if layouts <= max_layouts:
                cols = np.concatenate([np.arange(a, b) for a, b in layout.spans])
                same = np.all(rows[:, cols] == rows[0, cols], axis=1)
            else:
                same = np.arange(todo.size) == 0
            groups.append(Group(todo[same], template, _gather(rows[same], layout, order),
                                None))
            todo, rows = todo[~same], rows[~same]
    return groups


Column = namedtuple('Column', 'positions dtype shape elements blocks')


def _blocks(elements):
    """Return (start, stride, n, width) if ``elements`` are n equal runs at one stride."""
    if not elements.size:
        return None
    gaps = np.flatnonzero(np.diff(elements) != 1)
    width = int(gaps[0]) + 1 if gaps.size else elements.size
    n = elements.size // width
    if n * width != elements.size:
        return None
    runs = elements.reshape(n, width)
    stride = int(runs[1, 0] - runs[0, 0]) if n > 1 else width
    if np.array_equal(runs, runs[0, 0] + stride * np.arange(n)[:, None] + np.arange(width)):
        return int(runs[0, 0]), stride, n, width
    return None


class Plan:
    """
    One message structure compiled to byte offsets: encode by writing numbers in place.

    ``template`` (a dict, as for ``encode``) fixes strings and sequence lengths and gives
    every field not written later. A column is a numeric field path (``'effort'``,
    ``'poses.pose.position.x'``, shapes as ``decode_many`` gives them) or a prefix of
    several of one type (``'poses.pose'``: every double under it in message order).
    """

    def __init__(self, msgtype, template):
        data, self.layout = _encode(msgtype, template)
        self.msgtype = msgtype
        self.data = np.frombuffer(data, dtype=np.uint8)
        # One message, 4 bytes in: every CDR-aligned number is then aligned in memory (CDR
        # aligns relative to the end of the header), so columns are written through typed
        # views; the slack lets a strided block view run past the last field.
        self.size = len(data)
        self._padded = np.zeros(-(-(2 * self.size + 8) // 8) * 8, dtype=np.uint8)
        self._padded[4:4 + self.size] = self.data
        self._columns = {}
        self._writers = {}

    def _column(self, path):
        """Return the ``Column`` of a field path or prefix (where its numbers sit)."""
        column = self._columns.get(path)
        if column is not None:
            return column
        leaves = self.layout.leaves
        if path in leaves:
            entries = leaves[path]
            shape = _column_shape(self.layout, path, 1)[1:]
        else:
            entries = [leaf for key, found in leaves.items() if key.startswith(path + '.')
                       for leaf in found]
            if not entries:
                raise ValueError(f'{self.msgtype} template has no numeric field {path!r}')
            shape = (sum(leaf.count for leaf in entries),)
        fmts = {leaf.fmt for leaf in entries}
        if len(fmts) != 1:
            raise ValueError(f'{self.msgtype}: the fields under {path!r} differ in type')
        fmt = fmts.pop()
        size = _size(fmt)
        starts = np.sort([leaf.offset + size * i for leaf in entries
                          for i in range(leaf.count)]).astype(np.int64)
        positions = (starts[:, None] + np.arange(size)).ravel()
        elements = (starts + 4) // size
        column = self._columns[path] = Column(positions, np.dtype('<' + fmt), shape,
                                              elements, _blocks(elements))
        return column

    def _writer(self, paths):
        """Return a buffer of its own for this set of columns, with typed views onto each."""
        buf = self._padded.copy()
        targets = []
        for path in paths:
            column = self._column(path)
            view = buf.view(column.dtype)
            if column.blocks is None:
                targets.append((path, column, view, column.elements))
                continue
            start, stride, n, width = column.blocks
            targets.append((path, column, view[start:start + stride * n].reshape(n, stride)
                            [:, :width], None))
        return buf[4:4 + self.size], targets, threading.Lock()

    def encode(self, columns):
        """
        Return the bytes of one message: the template with ``columns`` written in.

        Values broadcast (a scalar fills a whole column). Each set of column names keeps a
        buffer of its own, in which every call rewrites all of them, so nothing goes stale.
        """
        key = tuple(columns)
        writer = self._writers.get(key)
        if writer is None:
            writer = self._writers.setdefault(key, self._writer(key))
        out, targets, lock = writer
        with lock:
            for (path, column, target, elements), values in zip(targets, columns.values()):
                try:
                    if elements is not None:
                        target[elements] = np.ravel(values)
                        continue
                    try:
                        target[...] = values
                    except ValueError:      # one flat run of values for several blocks
                        target[...] = np.reshape(values, target.shape)
                except (ValueError, TypeError):
                    raise ValueError(f'{path}: expected shape {column.shape}, got '
                                     f'{np.shape(values)}') from None
            return out.tobytes()

    def encode_rows(self, columns):
        """Return one message per row of ``columns`` (first axis: the message) as bytes."""
        k = len(next(iter(columns.values()))) if columns else 0
        rows = np.tile(self.data, (k, 1))
        for path, values in columns.items():
            column = self._column(path)
            values = np.asarray(values)
            if values.shape != (k,) + column.shape:
                raise ValueError(f'{path}: expected shape {(k,) + column.shape}, got '
                                 f'{values.shape}')
            raw = np.ascontiguousarray(values, dtype=column.dtype)
            rows[:, column.positions] = raw.view(np.uint8).reshape(k, -1)
        return [row.tobytes() for row in rows]


def encode_many(msgtype, template, columns):
    """
    Encode one message per row of ``columns`` with the structure of ``template``.

    ``template`` fixes strings and sequence lengths; ``columns`` maps numeric field paths
    (``'pose.position.x'``, ``'effort'``, ``'poses.pose.position.x'``) to arrays whose first
    axis is the message; shapes follow ``decode_many``. Returns a list of bytes.
    """
    return Plan(msgtype, template).encode_rows(columns)


# ---------------------------------------------------------------------------- stamps

def header_stamp_ns(data):
    """Return the header stamp [ns] of a serialized stamped message (its first field)."""
    order = _ENCAPSULATIONS.get(bytes(data[:2]))
    if order is None or len(data) < 12:
        raise ValueError('not a stamped CDR message (bad header or too short)')
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def header_stamps_ns(payloads):
    """Return the header stamps [ns] of serialized stamped messages as an int64 array."""
    return np.array([header_stamp_ns(raw) for raw in payloads], dtype=np.int64)


def with_header_stamp(data, nanoseconds):
    """Return ``data`` (a little-endian stamped message) with its header stamp replaced."""
    if bytes(data[:2]) != ENCAPSULATION_LE[:2] or len(data) < 12:
        raise ValueError('not a little-endian stamped CDR message')
    buf = bytearray(data)
    struct.pack_into('<iI', buf, 4, *divmod(int(nanoseconds), 1_000_000_000))
    return bytes(buf)
