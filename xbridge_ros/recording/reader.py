"""Reading recordings back: a streaming pass that survives a killed writer."""

from __future__ import annotations

import os
import re
import stat
import struct
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.records import (
    Channel,
    DataEnd,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)

from .cdr import DECODERS
from .errors import RecordingError
from .msgdefs import BOOL, FLOAT64, FLOAT64_MULTI_ARRAY, normalize_type

MCAP_MAGIC = b"\x89MCAP0\r\n"

@dataclass
class Recording:
    """A recording read by :func:`read_recording`. All times are integer ns."""

    path: Path
    """The path given to :func:`read_recording` (bag directory or ``.mcap`` file)."""
    files: list[Path]
    """The ``.mcap`` files read, in order."""
    profile: str
    """MCAP header profile (``ros2`` for files written by :class:`RecordingWriter`)."""
    metadata: dict[str, dict[str, str]]
    """Metadata records, ``{name: {key: value}}`` (e.g. ``xbridge``, ``rosbag2``)."""
    types: dict[str, str]
    """Channel message types, ``{topic: "pkg/msg/Type"}``."""
    channel_metadata: dict[str, dict[str, str]]
    """Channel metadata (``offered_qos_profiles``, ``topic_type_hash``) per topic."""
    messages: dict[str, list[tuple[int, Any]]]
    """Per topic, ``(log_time_ns, value)`` in file order: Float64 -> float, Bool -> bool,
    Float64MultiArray -> tuple of floats; other CDR types are decoded with mcap_ros2."""
    truncated: bool
    """True if the file ended before the MCAP footer (e.g. the writer was killed); the
    messages are those of the complete chunks before the cut."""

    @property
    def message_count(self) -> int:
        """Total number of messages read."""
        return sum(len(v) for v in self.messages.values())

    def times_ns(self, topic: str) -> np.ndarray:
        """Log times of ``topic`` as an int64 array of ns."""
        return np.fromiter((t for t, _ in self._topic(topic)), dtype=np.int64)

    def values(self, topic: str) -> np.ndarray:
        """Values of ``topic`` as an array: float64 / bool, or 2-D float64 for equal-length
        Float64MultiArray messages."""
        values = [v for _, v in self._topic(topic)]
        if self.types[topic] == FLOAT64_MULTI_ARRAY:
            if len({len(v) for v in values}) > 1:
                raise RecordingError(f"{topic!r} has arrays of different lengths")
            if not values:
                return np.empty((0, 0))
            return np.array(values, dtype=np.float64).reshape(len(values), -1)
        dtype = {FLOAT64: np.float64, BOOL: np.bool_}.get(self.types[topic], object)
        return np.array(values, dtype=dtype)

    def _topic(self, topic: str) -> list[tuple[int, Any]]:
        try:
            return self.messages[topic]
        except KeyError:
            raise RecordingError(f"recording {self.path} has no channel {topic!r}") from None


class _Truncated(Exception):
    """The input ended inside a record."""


class _StrictInput:
    """Sequential reader that raises _Truncated instead of returning a short read."""

    def __init__(self, fp: Any, pos: int) -> None:
        self._fp = fp
        self.pos = pos  # bytes already consumed from fp
        st = os.fstat(fp.fileno())
        self._regular = stat.S_ISREG(st.st_mode)
        self._size = st.st_size

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            raise ValueError("invalid record length")
        if self._regular and self.pos + n > self._size:
            self._size = os.fstat(self._fp.fileno()).st_size  # the file may still be growing
            if self.pos + n > self._size:
                raise _Truncated  # without trying to allocate a bogus huge length
        data = self._fp.read(n)
        if len(data) < n:
            raise _Truncated
        self.pos += n
        return data


class _FileState:
    """Per-file reading state (channel ids are per file)."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, tuple[str, Callable[[bytes], Any]]] = {}
        self.statistics: Statistics | None = None
        self.count = 0


def _mcap_files(path: Path) -> list[Path]:
    if path.is_dir():
        files = sorted(
            path.glob("*.mcap"),
            key=lambda p: (int(m.group(1)) if (m := re.search(r"_(\d+)$", p.stem)) else -1,
                           p.name),
        )
        if not files:
            raise RecordingError(f"no .mcap file in directory {path}")
        return files
    if not path.exists():
        raise RecordingError(f"no such recording: {path}")
    return [path]


def read_recording(
    path: str | os.PathLike[str], expected_types: Mapping[str, str] | None = None
) -> Recording:
    """Read a recording (bag directory or ``.mcap`` file) in one streaming, non-seeking pass.

    Returns a :class:`Recording` with per-topic ``(log_time_ns, value)`` lists (times in ns).
    A file cut at any byte (e.g. after SIGKILL) is read up to its last complete chunk and gives
    ``truncated=True``. ``expected_types`` (``{topic: msg_type}``) makes a channel of another
    type an error. Raises :class:`RecordingError` for a missing/empty/non-MCAP/corrupt file, an
    unexpected channel type, or a log time going backwards on a channel.
    """
    path = Path(path)
    expected = {t: normalize_type(m) for t, m in (expected_types or {}).items()}
    rec = Recording(path, _mcap_files(path), "", {}, {}, {}, {}, False)
    last_ns: dict[str, int] = {}
    for file in rec.files:
        _read_file(file, rec, expected, last_ns)
    return rec


def _read_file(
    file: Path, rec: Recording, expected: dict[str, str], last_ns: dict[str, int]
) -> None:
    try:
        fp = open(file, "rb")
    except OSError as exc:
        raise RecordingError(f"cannot open recording {file}: {exc.strerror}") from None
    with fp:
        head = fp.read(len(MCAP_MAGIC))
        if not head:
            raise RecordingError(f"not an MCAP file: {file} is empty")
        if head != MCAP_MAGIC[: len(head)]:
            raise RecordingError(f"not an MCAP file: {file} (bad magic)")
        if len(head) < len(MCAP_MAGIC):
            rec.truncated = True
            return
        src = _StrictInput(fp, len(head))
        state = _FileState()
        footer = False
        try:
            footer = _read_records(src, file, rec, state, expected, last_ns)
            if footer and src.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise RecordingError(f"corrupt MCAP file {file}: bad magic after footer")
        except _Truncated:
            rec.truncated = True
            return
        except RecordingError:
            raise
        except Exception as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise RecordingError(
                f"corrupt MCAP file {file} near byte {src.pos}: {msg}"
            ) from exc
        if not footer:  # pragma: no cover - the loop only returns at a footer
            rec.truncated = True
        elif state.statistics is not None and state.statistics.message_count != state.count:
            raise RecordingError(
                f"corrupt MCAP file {file}: {state.count} messages read but the statistics "
                f"record counts {state.statistics.message_count}"
            )


_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQII")
#: Top-level records parsed with the mcap library (the rest are skipped; chunks are parsed
#: here, message indexes are not needed for a sequential pass).
_MCAP_RECORDS = {0x01: Header, 0x03: Schema, 0x04: Channel, 0x0C: Metadata, 0x0B: Statistics,
                 0x0F: DataEnd}


def _parse_record(opcode: int, body: bytes) -> Any:
    """One non-message record (Header, Schema, Channel, Metadata, Statistics, DataEnd) parsed
    by the mcap library, or None for a record type this reader does not need."""
    cls = _MCAP_RECORDS.get(opcode)
    if cls is None:
        return None
    stream = ReadDataStream(BytesIO(body))
    record = cls.read(stream)
    if stream.count > len(body):  # pragma: no cover - BytesIO short reads raise earlier
        raise ValueError("record longer than its length")
    return record


def _chunk_records(body: bytes) -> bytes:
    """The decompressed, CRC-checked records of a Chunk record body."""
    _start, _end, size, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
    off = _CHUNK_HEAD.size
    compression = body[off:off + clen].decode("utf-8")
    off += clen
    (rlen,) = struct.unpack_from("<Q", body, off)
    off += 8
    if off + rlen > len(body):
        raise ValueError("chunk records longer than the chunk")
    data = body[off:off + rlen]
    if compression == "zstd":
        import zstandard

        data = zstandard.decompress(data, size)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(data)
    elif compression:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if len(data) != size:
        raise ValueError(f"chunk decompresses to {len(data)} bytes, header says {size}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _read_records(src: _StrictInput, file: Path, rec: Recording, state: _FileState,
                  expected: dict[str, str], last_ns: dict[str, int]) -> bool:
    """Read the records after the magic; return True if the footer was reached.

    A sequential pass that parses messages (top level or in chunks) with ``struct`` and
    skips message indexes; other records go through the mcap library.
    """
    read = src.read
    unpack_head = _RECORD_HEAD.unpack
    while True:
        opcode, length = unpack_head(read(9))
        body = read(length)
        if opcode == 0x06:
            _chunk_messages(_chunk_records(body), file, rec, state, expected, last_ns)
        elif opcode == 0x05:
            ch, _seq, t, _pub = _MESSAGE_HEAD.unpack_from(body, 0)
            _handle(Message(ch, t, body[22:], _pub, _seq), file, rec, state, expected, last_ns)
        elif opcode == 0x02:
            return True
        elif opcode in _MCAP_RECORDS:
            _handle(_parse_record(opcode, body), file, rec, state, expected, last_ns)


def _chunk_messages(data: bytes, file: Path, rec: Recording, state: _FileState,
                    expected: dict[str, str], last_ns: dict[str, int]) -> None:
    """Handle the records of one decompressed chunk (the message loop is the hot path)."""
    unpack_head = _RECORD_HEAD.unpack_from
    unpack_msg = _MESSAGE_HEAD.unpack_from
    channels = state.channels
    messages = rec.messages
    off, end = 0, len(data)
    count = 0
    try:
        while off < end:
            opcode, length = unpack_head(data, off)
            off += 9
            stop = off + length
            if stop > end:
                raise ValueError("record runs past the end of its chunk")
            if opcode == 0x05:
                ch, _seq, t, _pub = unpack_msg(data, off)
                entry = channels.get(ch)
                if entry is None:
                    raise RecordingError(
                        f"corrupt MCAP file {file}: message on unknown channel {ch}")
                topic, decode = entry
                if t < last_ns.get(topic, -1):
                    raise RecordingError(
                        f"log time goes backwards on channel {topic!r} in {file}: "
                        f"{t} ns after {last_ns[topic]} ns")
                last_ns[topic] = t
                try:
                    value = decode(data[off + 22:stop])
                except RecordingError as exc:
                    raise RecordingError(
                        f"corrupt message on {topic!r} at {t} ns in {file}: {exc}") from None
                messages[topic].append((t, value))
                count += 1
            elif opcode in (0x03, 0x04):
                _handle(_parse_record(opcode, data[off:stop]), file, rec, state, expected,
                        last_ns)
            off = stop
    finally:
        state.count += count


def _handle(
    record: Any,
    file: Path,
    rec: Recording,
    state: _FileState,
    expected: dict[str, str],
    last_ns: dict[str, int],
) -> None:
    if isinstance(record, Message):
        try:
            topic, decode = state.channels[record.channel_id]
        except KeyError:
            raise RecordingError(
                f"corrupt MCAP file {file}: message on unknown channel {record.channel_id}"
            ) from None
        t = record.log_time
        if t < last_ns.get(topic, -1):
            raise RecordingError(
                f"log time goes backwards on channel {topic!r} in {file}: "
                f"{t} ns after {last_ns[topic]} ns"
            )
        last_ns[topic] = t
        try:
            value = decode(record.data)
        except RecordingError as exc:
            raise RecordingError(
                f"corrupt message on {topic!r} at {t} ns in {file}: {exc}"
            ) from None
        rec.messages[topic].append((t, value))
        state.count += 1
    elif isinstance(record, Schema):
        state.schemas.setdefault(record.id, record)
    elif isinstance(record, Channel):
        if record.id not in state.channels:
            _add_channel(record, file, rec, state, expected)
    elif isinstance(record, Metadata):
        rec.metadata[record.name] = dict(record.metadata)
    elif isinstance(record, Header):
        rec.profile = rec.profile or record.profile
    elif isinstance(record, Statistics):
        state.statistics = record
    elif isinstance(record, DataEnd):
        pass


def _add_channel(
    channel: Channel, file: Path, rec: Recording, state: _FileState, expected: dict[str, str]
) -> None:
    schema = state.schemas.get(channel.schema_id)
    if schema is None:
        raise RecordingError(
            f"corrupt MCAP file {file}: channel {channel.topic!r} has unknown schema"
        )
    try:
        msg_type = normalize_type(schema.name)
    except RecordingError:
        msg_type = schema.name
    topic = channel.topic
    want = expected.get(topic)
    if want is not None and want != msg_type:
        raise RecordingError(
            f"channel {topic!r} in {file} has type {msg_type}, expected {want}"
        )
    known = rec.types.get(topic)
    if known is not None and known != msg_type:
        raise RecordingError(
            f"channel {topic!r} in {file} has type {msg_type}, earlier {known}"
        )
    if channel.message_encoding != "cdr":
        decode: Callable[[bytes], Any] = bytes
    elif msg_type in DECODERS:
        decode = DECODERS[msg_type]
    else:
        decode = _generic_decoder(schema)
    rec.types[topic] = msg_type
    rec.channel_metadata.setdefault(topic, dict(channel.metadata))
    rec.messages.setdefault(topic, [])
    state.channels[channel.id] = (topic, decode)


def _generic_decoder(schema: Schema) -> Callable[[bytes], Any]:
    """mcap_ros2 decoder for CDR types other than the ones decoded here (raw bytes if absent)."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:  # pragma: no cover
        return bytes
    decoder = DecoderFactory().decoder_for("cdr", schema)
    return decoder if decoder is not None else bytes


def require_channels(rec: Recording, required: Mapping[str, str]) -> None:
    """Raise RecordingError naming the first channel of ``required`` (``{topic: msg_type}``)
    that ``rec`` lacks or has with another type."""
    for topic, msg_type in required.items():
        want = normalize_type(msg_type)
        have = rec.types.get(topic)
        if have is None:
            present = ", ".join(sorted(rec.types)) or "none"
            raise RecordingError(
                f"recording {rec.path} has no channel {topic!r} ({want}); channels: {present}"
            )
        if have != want:
            raise RecordingError(
                f"channel {topic!r} in {rec.path} has type {have}, expected {want}"
            )
