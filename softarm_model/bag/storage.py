"""
rosbag2 storage: MCAP files and ``metadata.yaml``, as ROS 2 Jazzy writes them.

Messages stay raw CDR here (bytes per topic); ``bag.recording_io`` turns them into arrays.
Reading frames every MCAP record itself so that a truncated or corrupt file is reported
with how far it was readable, and ``salvage`` keeps the readable part and counts the rest.
"""
from dataclasses import dataclass, field
from io import BytesIO
import json
import os
import struct
import zlib

import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import get_chunk_data_stream
from mcap.writer import CompressionType, Writer
from softarm_model.bag.msgdefs import schema_text, type_hash
from softarm_model.files import atomic_path, load_yaml_text, read_yaml
import yaml
import zstandard

MAGIC = b'\x89MCAP0\r\n'
VERSION = 9
ROS_DISTRO = 'jazzy'
COMPRESSIONS = {None: CompressionType.NONE, 'none': CompressionType.NONE,
                'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
# The offered QoS of a default rclpy publisher (reliable, volatile, keep last 10).
DEFAULT_QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
               'durability': 'volatile', 'deadline': _INFINITE, 'lifespan': _INFINITE,
               'liveliness': 'automatic', 'liveliness_lease_duration': _INFINITE,
               'avoid_ros_namespace_conventions': False}


@dataclass
class Topic:
    """Raw messages of one topic in the order they are stored."""

    name: str
    msgtype: str
    log_times: list = field(default_factory=list)   # [ns]
    payloads: list = field(default_factory=list)    # CDR bytes


@dataclass
class Bag:
    """What a bag holds: topics, custom_data, and what could not be read."""

    path: str
    topics: dict                  # name -> Topic
    custom_data: dict             # rosbag2 custom_data (str -> str)
    lost: dict                    # topic name (or '?' when unknown) -> messages lost
    damage: list                  # per damaged file: what was readable and why it stopped
    metadata: dict = None         # parsed metadata.yaml (rosbag2_bagfile_information)


# ---------------------------------------------------------------------------- YAML


def _scalar(value):
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    text = str(value)
    plain = text and '\n' not in text and text == text.strip()
    try:
        plain = plain and yaml.safe_load(f'k: {text}') == {'k': text}
    except yaml.YAMLError:
        plain = False
    return text if plain else json.dumps(text, ensure_ascii=False)


def _emit(value, indent, lines, key=None):
    pad = ' ' * indent
    head = f'{pad}{key}:' if key is not None else None
    inner = indent + 2 if head else indent
    if isinstance(value, dict) and value:
        if head:
            lines.append(head)
        for k, v in value.items():
            _emit(v, inner, lines, k)
    elif isinstance(value, list) and value:
        if head:
            lines.append(head)
        for item in value:
            sub = []
            _emit(item, inner + 2, sub)
            lines.append(' ' * inner + '- ' + sub[0][inner + 2:])
            lines.extend(sub[1:])
    else:
        if isinstance(value, (dict, list)):
            text = '{}' if isinstance(value, dict) else '[]'
        else:
            text = _scalar(value)
        lines.append(f'{head} {text}' if head else f'{pad}{text}')


def dump_yaml(tree):
    """Return ``tree`` as block YAML laid out as yaml-cpp (and so rosbag2) emits it."""
    lines = []
    _emit(tree, 0, lines)
    return '\n'.join(lines) + '\n'


# ---------------------------------------------------------------------------- writing


def _check_directory(path):
    """Create the parent of ``path``; a bag there may be replaced, anything else is refused."""
    if os.path.lexists(path):
        if not os.path.isdir(path) or os.path.islink(path):
            raise ValueError(f'{path} exists and is not a directory')
        entries = os.listdir(path)
        if any(not (e == 'metadata.yaml' or e.endswith('.mcap')) for e in entries):
            raise ValueError(f'{path} exists and holds files other than a bag; not replacing')
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)


def write_bag(path, topics, custom_data=None, compression=None, qos=None,
              chunk_size=1024 * 1024):
    """
    Write a rosbag2 directory: ``metadata.yaml`` plus ``<dir>_0.mcap``.

    ``topics`` is a list of ``Topic``; messages are stored in log-time order across topics.
    ``compression`` is None, 'zstd' or 'lz4' (chunk compression, as rosbag2's storage
    presets do; metadata.yaml then still says compression_format ""); ``chunk_size`` is the
    uncompressed chunk size [bytes]. Returns the path.
    """
    if compression not in COMPRESSIONS:
        raise ValueError(f'compression must be None, "zstd" or "lz4", got {compression!r}')
    path = os.path.normpath(path)
    name = os.path.basename(path) + '_0.mcap'
    _check_directory(path)
    order = sorted((t, i, k) for i, topic in enumerate(topics)
                   for k, t in enumerate(topic.log_times))
    if order and order[0][0] < 0:
        raise ValueError('message times must not be negative (MCAP log times are unsigned)')
    start = order[0][0] if order else 0
    duration = order[-1][0] - start if order else 0
    offered = dump_yaml([qos or DEFAULT_QOS]).rstrip('\n')
    info = {
        'version': VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': len(order),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': [qos or DEFAULT_QOS],
                                'type_description_hash': type_hash(t.msgtype)},
             'message_count': len(t.log_times)} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [name],
        'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': len(order)}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }
    with atomic_path(path, directory=True) as tmp:     # the bag appears whole or not at all
        with open(os.path.join(tmp, name), 'wb') as stream:
            _write_mcap(stream, topics, order, info, offered,
                        Writer(stream, compression=COMPRESSIONS[compression],
                               chunk_size=chunk_size))
        with open(os.path.join(tmp, 'metadata.yaml'), 'w', encoding='utf-8') as stream:
            stream.write(dump_yaml({'rosbag2_bagfile_information': info}))
    return path


def _write_mcap(stream, topics, order, info, offered, writer):
    """Write the schemas, channels, messages (in ``order``) and the rosbag2 metadata."""
    writer.start(profile='ros2', library='softarm_model (mcap-python)')
    schemas, channels = {}, []
    for topic in topics:
        if topic.msgtype not in schemas:
            schemas[topic.msgtype] = writer.register_schema(
                topic.msgtype, 'ros2msg', schema_text(topic.msgtype).encode('utf-8'))
        channels.append(writer.register_channel(
            topic.name, 'cdr', schemas[topic.msgtype],
            {'offered_qos_profiles': offered, 'topic_type_hash': type_hash(topic.msgtype)}))
    for log_time, i, k in order:
        writer.add_message(channels[i], log_time, topics[i].payloads[k], log_time, 0)
    writer.flush()
    writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(info),
                                    'ROS_DISTRO': ROS_DISTRO})
    writer.finish()


# ---------------------------------------------------------------------------- reading


class _Damaged(Exception):
    """A file stops being readable at ``offset``."""

    def __init__(self, offset, reason):
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


def _parse(record_class, body):
    try:
        return record_class.read(ReadDataStream(BytesIO(body)))
    except (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError,
            MemoryError) as err:
        raise ValueError(f'{record_class.__name__} record does not parse: {err}') from None


class _FileReader:
    """Records of one MCAP file, framed by hand so that damage has an exact offset."""

    def __init__(self, path, salvage):
        self.path = path
        self.salvage = salvage
        with open(path, 'rb') as stream:
            self.data = stream.read()
        self.size = len(self.data)
        self.schemas, self.channels = {}, {}
        self.messages = {}          # channel id -> ([log_time], [payload])
        self.count = 0
        self.lost = {}              # channel id -> messages in skipped chunks
        self.metadata = {}          # metadata records by name
        self.problems = []          # what was skipped or where reading stopped
        self.readable = 8           # end of the last whole record read
        self._skipped_chunk = False

    def read(self):
        """Read the whole file; return self."""
        if self.data[:8] != MAGIC:
            raise ValueError(f'{self.path} is not an MCAP file (its first bytes are not the '
                             f'MCAP magic)')
        try:
            self._records()
        except _Damaged as err:
            self.problems.append(err.reason)
        return self

    @property
    def damage(self):
        """Describe what was lost in this file (None if it read whole)."""
        if not self.problems:
            return None
        return {'file': self.path, 'size': self.size, 'readable_bytes': self.readable,
                'messages_recovered': self.count, 'problems': list(self.problems)}

    def conflict(self, problem):
        """Note damage that does not stop reading (fatal without salvage)."""
        if not self.salvage:
            raise ValueError(f'{self.path} is damaged: {problem}; use --salvage to keep the '
                             f'readable part')
        if problem not in self.problems:
            self.problems.append(problem)

    def summary_counts(self):
        """Messages per channel id by the Statistics record, if the summary CRC holds."""
        data, footer = self.data, self.size - 8 - 29
        if footer < 8 or data[-8:] != MAGIC or data[footer] != Opcode.FOOTER:
            return None
        start, _, crc = struct.unpack_from('<QQI', data, footer + 9)
        if not crc or not 8 <= start <= footer or \
                zlib.crc32(data[start:footer + 25]) != crc:
            return None
        pos = start
        while pos + 9 <= footer:
            opcode, length = struct.unpack_from('<BQ', data, pos)
            if opcode == Opcode.STATISTICS:
                try:
                    stats = _parse(Statistics, data[pos + 9:pos + 9 + length])
                except ValueError:
                    return None
                counts = dict(stats.channel_message_counts)
                return counts if counts or not stats.message_count else None
            pos += 9 + length
        return None

    def _stop(self, reason):
        if not self.salvage:
            raise ValueError(
                f'{self.path} is {reason}: readable up to byte {self.readable} of {self.size} '
                f'({self.count} messages); use --salvage to keep the readable part')
        raise _Damaged(self.readable, reason)

    def _records(self):
        data, pos = self.data, self.readable
        while True:
            if pos + 9 > self.size:
                self._stop('truncated (it ends before the MCAP footer)')
            opcode, length = struct.unpack_from('<BQ', data, pos)
            end = pos + 9 + length
            if (end > self.size or opcode == 0) and self.salvage:
                resume = self._resync(pos + 1)
                if resume is not None:      # damage in between: read on at the next chunk
                    self.problems.append(f'unreadable bytes {pos}-{resume} skipped')
                    self._skipped_chunk = False
                    pos = self.readable = resume
                    continue
            if end > self.size:
                if opcode == Opcode.CHUNK and self.salvage:
                    self._commit(self._partial_chunk(data[pos + 9:]))
                self._stop(f'truncated (the record at byte {pos} runs past the end)')
            if opcode == Opcode.FOOTER:
                self.readable = end
                return
            try:
                self._record(opcode, data, pos, end)
            except ValueError as err:
                if opcode != Opcode.CHUNK or not self.salvage:
                    self._stop(f'corrupt at byte {pos} ({err})')
                self._skipped_chunk = True
                self.problems.append(f'corrupt chunk at byte {pos} skipped ({err})')
            pos = self.readable = end

    def _resync(self, start):
        """Return the offset of the next chunk after ``start`` that reads whole (or None)."""
        data = self.data
        pos = data.find(b'\x06', start)
        while pos != -1 and pos + 9 <= self.size:
            end = pos + 9 + struct.unpack_from('<Q', data, pos + 1)[0]
            if end <= self.size:
                try:
                    stream, size = get_chunk_data_stream(_parse(Chunk, data[pos + 9:end]),
                                                         validate_crc=True)
                    if self._inner(stream.read(size) if size else b'', strict=True):
                        return pos
                except (McapError, ValueError, RuntimeError, zstandard.ZstdError,
                        struct.error, IndexError, EOFError, OverflowError, MemoryError):
                    pass
            pos = data.find(b'\x06', pos + 1)
        return None

    def _record(self, opcode, data, pos, end):
        body = data[pos + 9:end]
        if opcode == Opcode.CHUNK:
            chunk = _parse(Chunk, body)
            try:
                stream, size = get_chunk_data_stream(chunk, validate_crc=True)
            except (McapError, ValueError, RuntimeError, zstandard.ZstdError, OverflowError,
                    MemoryError) as err:
                raise ValueError(f'chunk does not decompress: {err}') from None
            self._commit(self._inner(stream.read(size) if size else b'', strict=True))
            self._skipped_chunk = False
        elif opcode == Opcode.MESSAGE_INDEX:
            if self._skipped_chunk:
                index = _parse(MessageIndex, body)
                self.lost[index.channel_id] = self.lost.get(index.channel_id, 0) + \
                    len(index.records)
        elif opcode == Opcode.METADATA:
            record = _parse(Metadata, body)
            self.metadata[record.name] = record.metadata
        elif opcode in (Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL):
            self._commit(self._inner(data[pos:end], strict=True))

    @staticmethod
    def _inner(data, strict):
        """Parse the schema, channel and message records in ``data``; return them."""
        items = []
        pos, size = 0, len(data)
        while pos + 9 <= size:
            opcode, length = struct.unpack_from('<BQ', data, pos)
            end = pos + 9 + length
            if end > size:
                break
            if opcode == Opcode.MESSAGE:
                if length < 22:
                    raise ValueError(f'message record at byte {pos} is too short')
                channel, _, log_time = struct.unpack_from('<HIQ', data, pos + 9)
                items.append((channel, log_time, data[pos + 31:end]))
            elif opcode == Opcode.SCHEMA:
                items.append(_parse(Schema, data[pos + 9:end]))
            elif opcode == Opcode.CHANNEL:
                items.append(_parse(Channel, data[pos + 9:end]))
            pos = end
        if strict and pos != size:
            raise ValueError(f'its records run past its end at byte {pos}')
        return items

    def _commit(self, items):
        for item in items:
            if isinstance(item, (Schema, Channel)):
                known = self.schemas if isinstance(item, Schema) else self.channels
                first = known.setdefault(item.id, item)
                if first != item:               # the summary repeats them: a damaged copy
                    self.conflict(f'{type(item).__name__.lower()} {item.id} is defined twice '
                                  f'differently (a damaged copy; the first is kept)')
            else:
                times, payloads = self.messages.setdefault(item[0], ([], []))
                times.append(item[1])
                payloads.append(item[2])
                self.count += 1

    def _partial_chunk(self, body):
        """Whole records at the start of a chunk that truncation cut off (best effort)."""
        try:
            (n,) = struct.unpack_from('<I', body, 28)
            compression = body[32:32 + n].decode('utf-8')
            data = body[40 + n:]
            if compression == 'zstd':
                data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
            elif compression == 'lz4':
                data = lz4.frame.LZ4FrameDecompressor().decompress(data)
            elif compression:
                return []
            return self._inner(bytes(data), strict=False)
        except (struct.error, UnicodeDecodeError, ValueError, RuntimeError,
                zstandard.ZstdError, OverflowError, MemoryError):
            return []


def _load_metadata(path):
    meta_path = os.path.join(path, 'metadata.yaml')
    doc = read_yaml(meta_path, meta_path)
    try:
        info = doc['rosbag2_bagfile_information']
        paths = info['relative_file_paths']
    except (KeyError, TypeError):
        raise ValueError(f'{meta_path} is not a rosbag2 metadata file (no '
                         f'rosbag2_bagfile_information.relative_file_paths)') from None
    if not isinstance(info, dict) or not isinstance(paths, list) or \
            not all(isinstance(p, str) and p for p in paths):
        raise ValueError(f'{meta_path}: relative_file_paths must be a list of file names, got '
                         f'{paths!r}'[:200])
    files = paths
    if info.get('storage_identifier', 'mcap') != 'mcap':
        raise ValueError(f'{path}: storage_identifier {info["storage_identifier"]!r} is not '
                         f'supported, only mcap (convert with ros2 bag convert)')
    if info.get('compression_mode'):
        raise ValueError(f'{path}: file-level compression ({info["compression_mode"]}) is '
                         f'not supported; chunk compression (zstd, lz4) is')
    return info, [os.path.join(path, os.path.basename(f)) for f in files]


def _expected_counts(info):
    """Messages per file according to metadata.yaml, where it says."""
    counts = {}
    entries = (info or {}).get('files') or []
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, dict) and 'path' in entry and 'message_count' in entry:
            count = entry['message_count']
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                raise ValueError(f'metadata.yaml: files[{entry["path"]}].message_count must be '
                                 f'a whole number >= 0, got {count!r}'[:200])
            counts[os.path.basename(str(entry['path']))] = count
    return counts


def _reconcile(reader, want):
    """
    Count what a file lost: per channel id ('?': topic unknown), and whether exactly.

    The counts come from the summary's Statistics record when its CRC holds, else from the
    message indexes of skipped chunks and ``want`` (metadata.yaml's message_count for the
    file). A shortfall that no read problem explains (e.g. a damaged record header that
    made a chunk look like another record) is damage too.
    """
    found = {c: len(p) for c, (_, p) in reader.messages.items() if c in reader.channels}
    orphans = reader.count - sum(found.values())
    if orphans:
        reader.conflict(f'{orphans} messages on channels never defined (damaged channel ids)')
    total = sum(found.values())
    stats = reader.summary_counts()
    if stats is not None:
        missing = {c: n - found.get(c, 0) for c, n in stats.items() if n > found.get(c, 0)}
        extra = sum(max(n - stats.get(c, 0), 0) for c, n in found.items())
        known = True
    else:
        missing = {c: n for c, n in reader.lost.items() if n}
        extra = max(total - want, 0) if want is not None else 0
        if want is not None:
            short = want - total - sum(missing.values())
            if short > 0:
                missing['?'] = short
            for c in sorted(missing, key=str):      # indexes of a skipped record over-count
                cut = min(missing[c], max(-short, 0))
                missing[c] -= cut
                short += cut
            missing = {c: n for c, n in missing.items() if n}
        known = want is not None or not any(p.startswith('truncated') for p in reader.problems)
    if extra:
        reader.conflict(f'{extra} messages more than the file summary or metadata.yaml '
                        f'lists (damaged records)')
    if missing and not reader.problems:
        reader.conflict(f'{sum(missing.values())} messages that the file summary or '
                        f'metadata.yaml lists were not found (a damaged record header)')
    return missing, known


def read_bag(path, salvage=False):
    """
    Read every message of a rosbag2 directory or a bare ``.mcap`` file.

    Raises ValueError naming the file for a truncated or corrupt file (unless ``salvage``,
    which keeps the readable part and counts the lost messages in ``Bag.lost``).
    """
    path = os.fspath(path)
    info = None
    if os.path.isdir(path):
        if os.path.exists(os.path.join(path, 'metadata.yaml')):
            info, files = _load_metadata(path)
        else:
            files = sorted(os.path.join(path, f) for f in os.listdir(path)
                           if f.endswith('.mcap'))
        if not files:
            raise ValueError(f'{path} holds no .mcap file')
    elif os.path.isfile(path):
        files = [path]
    else:
        raise ValueError(f'no bag at {path} (not a directory or a file)')
    expected = _expected_counts(info)
    topics, lost, damage, custom = {}, {}, [], {}
    for file_path in files:
        if not os.path.isfile(file_path):
            if not salvage:
                raise ValueError(f'{path}: data file {file_path} listed in metadata.yaml is '
                                 f'missing')
            count = expected.get(os.path.basename(file_path))
            lost['?'] = lost.get('?', 0) + (count or 0)
            damage.append({'file': file_path, 'problems': ['missing'], 'messages_lost': count,
                           'lost_count_known': count is not None})
            continue
        reader = _FileReader(file_path, salvage).read()
        missing, known = _reconcile(reader, expected.get(os.path.basename(file_path)))
        for channel_id, (times, payloads) in reader.messages.items():
            channel = reader.channels.get(channel_id)
            if channel is not None:         # else a damaged channel id (counted as lost)
                _add(topics, channel, reader.schemas, times, payloads, file_path, info)
        for channel_id, count in missing.items():
            channel = reader.channels.get(channel_id)
            key = channel.topic if channel else '?'
            lost[key] = lost.get(key, 0) + count
        report = reader.damage
        if report:
            report['messages_lost'] = sum(missing.values())
            report['lost_count_known'] = known
            damage.append(report)
        if not info and 'rosbag2' in reader.metadata:
            custom.update(_custom_from_record(reader.metadata['rosbag2']))
    if info:
        data = info.get('custom_data') or {}
        if not isinstance(data, dict):
            raise ValueError(f'{path}: metadata.yaml custom_data must be a mapping, got '
                             f'{type(data).__name__}')
        custom = {str(k): str(v) for k, v in data.items()}
    return Bag(path=path, topics=topics, custom_data=custom, lost=lost, damage=damage,
               metadata=info)


def _custom_from_record(record):
    try:
        inner = load_yaml_text(record.get('serialized_metadata', ''), 'metadata') or {}
        return {str(k): str(v) for k, v in (inner.get('custom_data') or {}).items()}
    except (ValueError, AttributeError):
        return {}


def _topic_type(channel, schemas, info):
    schema = schemas.get(channel.schema_id)
    if schema is not None and schema.name:
        return schema.name
    entries = (info or {}).get('topics_with_message_count')
    for entry in entries if isinstance(entries, list) else []:
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if isinstance(meta, dict) and meta.get('name') == channel.topic:
            return str(meta.get('type') or '')
    return ''


def _add(topics, channel, schemas, times, payloads, file_path, info):
    if channel.message_encoding != 'cdr':
        raise ValueError(f'{file_path}: topic {channel.topic} is encoded as '
                         f'{channel.message_encoding!r}, not cdr')
    msgtype = _topic_type(channel, schemas, info)
    topic = topics.setdefault(channel.topic, Topic(channel.topic, msgtype))
    if topic.msgtype != msgtype:
        raise ValueError(f'{file_path}: topic {channel.topic} changes type from '
                         f'{topic.msgtype} to {msgtype}')
    topic.log_times.extend(times)
    topic.payloads.extend(payloads)
