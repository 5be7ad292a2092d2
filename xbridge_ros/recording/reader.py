"""Reading recordings back: a streaming pass that survives a killed writer.

Built on the ``mcap`` library's record types (:mod:`mcap.records`: Header, Schema, Channel,
Chunk, Metadata, Statistics, DataEnd are parsed by their ``read``) and :class:`mcap.opcode.Opcode`.
Two loops stay hand-written because the figures of ``benchmarks/bench_replay.py`` show they
are needed (60 s recording, 300 000 messages, 0.87 s to read):

* the top-level record loop: :class:`mcap.stream_reader.StreamReader` (``emit_chunks=True``)
  takes 0.44 s for the same file just to walk its 173 top-level records, because it parses
  every MessageIndex entry in Python; this loop skips message indexes (a sequential pass does
  not need them);
* the message loop inside a chunk: ``Message.read`` per message (a dataclass and a stream
  read each) would add ~0.6 s; ``struct.unpack_from`` on the decompressed chunk does not.

Every message, top-level or in a chunk, goes through the one checking loop
(:func:`_chunk_messages`).

Other people's bags: ``topics=`` decodes only the channels asked for (the others are listed
with their types but not decoded or kept, so memory follows the selected messages, not the
bag); a channel whose schema cannot be parsed (rosbag2's service-event schemas with a ``---``
line) is skipped with a reason in :attr:`Recording.skipped` instead of failing the file; a
rosbag2 directory is read in the order of its ``metadata.yaml`` file list, and file-compressed
bags (``compression_mode: file``, ``*.mcap.zstd`` / ``*.mcap.lz4``) are decompressed as a
stream.

Truncated or damaged: a writer killed mid-file never leaves the MCAP end magic, so a file cut
short (no footer) gives ``truncated=True``; a file that does end in the magic but whose records
cannot be walked to it (damage in the summary or footer, or in the data) is a one-line
RecordingError, never reported as a killed writer.
"""

from __future__ import annotations

import io
import os
import re
import stat
import struct
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Header,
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
    skipped: dict[str, str] = field(default_factory=dict)
    """Channels whose messages were not decoded because their schema cannot be parsed,
    ``{topic: one-line reason}`` (their messages are absent from :attr:`messages`)."""
    end_ns: int = -1
    """The last log time on any channel (also channels not selected by ``topics``), ns;
    -1 if there is no message."""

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

    def __init__(self, fp: Any, pos: int, regular: bool | None = None) -> None:
        self._fp = fp
        self.pos = pos  # bytes already consumed from fp
        self._regular = False
        self._size = 0
        if regular is not False:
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
        while len(data) < n and not self._regular:  # a decompressing stream: short reads
            more = self._fp.read(n - len(data))
            if not more:
                break
            data += more
        if len(data) < n:
            raise _Truncated
        self.pos += n
        return data


class _FileState:
    """Per-file reading state (channel ids are per file)."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        # channel id -> (topic, decoder), or (topic, None) for a channel not decoded
        self.channels: dict[int, tuple[str, Callable[[bytes], Any] | None]] = {}
        self.data_end = False
        self.statistics: Statistics | None = None
        self.count = 0
        self.wanted: Callable[[str], bool] | None = None
        self.decoders: dict[int, Callable[[bytes], Any] | None] = {}  # per schema id
        self.bad_schemas: dict[int, str] = {}


#: Suffixes of rosbag2's file compression (``compression_mode: file``) this reader opens.
FILE_COMPRESSIONS = (".zstd", ".lz4")


def _mcap_files(path: Path) -> list[Path]:
    if path.is_dir():
        listed = _listed_files(path)
        if listed is not None:
            return listed
        files = sorted(
            [p for p in path.iterdir() if p.name.endswith(".mcap")
             or any(p.name.endswith(".mcap" + c) for c in FILE_COMPRESSIONS)],
            key=lambda p: (int(m.group(1)) if (m := re.search(r"_(\d+)\.mcap", p.name))
                           else -1, p.name),
        )
        if not files:
            raise RecordingError(f"no .mcap file in directory {path}")
        return files
    if not path.exists():
        raise RecordingError(f"no such recording: {path}")
    return [path]


def _listed_files(bag: Path) -> list[Path] | None:
    """The files of a rosbag2 directory in the order its metadata.yaml lists them (None if
    there is no usable metadata.yaml: a killed recorder writes none)."""
    meta = bag / "metadata.yaml"
    if not meta.is_file():
        return None
    import yaml

    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        names = [str(n) for n in info.get("relative_file_paths") or []]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        raise RecordingError(f"{meta} is not a rosbag2 metadata file") from None
    if info.get("storage_identifier", "mcap") not in ("mcap", ""):
        raise RecordingError(f"bag {bag} is stored as {info['storage_identifier']!r}, not MCAP")
    files = [bag / n for n in names]
    for f in files:
        if not f.exists():
            raise RecordingError(f"{meta} lists {f.name}, which is missing")
    return files or None


def _open_input(file: Path) -> tuple[Any, bool]:
    """An open binary stream of ``file`` (decompressed for ``.mcap.zstd``/``.mcap.lz4``)
    and whether it is the regular file itself."""
    fp = open(file, "rb")
    if file.name.endswith(".zstd"):
        import zstandard

        return zstandard.ZstdDecompressor().stream_reader(fp, closefd=True), False
    if file.name.endswith(".lz4"):
        import lz4.frame

        return lz4.frame.LZ4FrameFile(fp, mode="rb"), False
    return fp, True


def read_recording(
    path: str | os.PathLike[str], expected_types: Mapping[str, str] | None = None, *,
    topics: Iterable[str] | Callable[[str], bool] | None = None,
) -> Recording:
    """Read a recording (bag directory or ``.mcap`` file) in one streaming, non-seeking pass.

    Returns a :class:`Recording` with per-topic ``(log_time_ns, value)`` lists (times in ns).
    A file cut at any byte (e.g. after SIGKILL) is read up to its last complete chunk and gives
    ``truncated=True``. ``expected_types`` (``{topic: msg_type}``) makes a channel of another
    type an error. ``topics`` (names, or a predicate on the name) selects the channels to
    decode: the others are listed in :attr:`Recording.types` but their messages are neither
    decoded nor kept (their log times still count in :attr:`Recording.end_ns`). A selected
    channel whose schema cannot be parsed is skipped (:attr:`Recording.skipped`). Raises
    :class:`RecordingError` for a missing/empty/non-MCAP/corrupt file, an unexpected channel
    type, or a log time going backwards on a channel.
    """
    path = Path(path)
    expected = {t: normalize_type(m) for t, m in (expected_types or {}).items()}
    if topics is None or callable(topics):
        wanted = topics
    else:
        names = frozenset(topics)
        wanted = names.__contains__
    rec = Recording(path, _mcap_files(path), "", {}, {}, {}, {}, False)
    last_ns: dict[str, int] = {}
    for file in rec.files:
        _read_file(file, rec, expected, last_ns, wanted)
    return rec


def _read_file(file: Path, rec: Recording, expected: dict[str, str], last_ns: dict[str, int],
               wanted: Callable[[str], bool] | None = None) -> None:
    try:
        fp, regular = _open_input(file)
    except OSError as exc:
        raise RecordingError(f"cannot open recording {file}: {exc.strerror}") from None
    with fp:
        try:
            head = fp.read(len(MCAP_MAGIC))
        except Exception as exc:  # a broken compressed stream
            raise RecordingError(f"cannot decompress {file}: {_first_line(exc)}") from None
        if not head:
            raise RecordingError(f"not an MCAP file: {file} is empty")
        if head != MCAP_MAGIC[: len(head)]:
            raise RecordingError(f"not an MCAP file: {file} (bad magic)")
        if len(head) < len(MCAP_MAGIC):
            rec.truncated = True
            return
        src = _StrictInput(fp, len(head), None if regular else False)
        state = _FileState()
        state.wanted = wanted
        footer = False
        try:
            footer = _read_records(src, file, rec, state, expected, last_ns)
            if footer and src.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise RecordingError(f"corrupt MCAP file {file}: bad magic after footer")
        except _Truncated:
            if regular and _ends_with_magic(fp):
                # a killed writer never writes the end magic: this file was finished, and
                # then damaged (e.g. a record length in its summary or footer)
                # (what xbridge recover does with it: see recording.recover)
                where, advice = (
                    ("summary or footer, after its complete data section",
                     "xbridge recover rewrites it from its data section") if state.data_end
                    else ("data section", "not a cut: xbridge recover cannot repair it"))
                raise RecordingError(
                    f"corrupt MCAP file {file}: damaged {where} (a record near byte "
                    f"{src.pos} runs past the end; {advice})") from None
            rec.truncated = True
            return
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(
                f"corrupt MCAP file {file} near byte {src.pos}: {_first_line(exc)}"
            ) from exc
        if not footer:  # pragma: no cover - the loop only returns at a footer
            rec.truncated = True
        elif state.statistics is not None and state.statistics.message_count != state.count:
            raise RecordingError(
                f"corrupt MCAP file {file}: {state.count} messages read but the statistics "
                f"record counts {state.statistics.message_count}"
            )


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _ends_with_magic(fp: Any) -> bool:
    """True if the regular file ``fp`` ends with the MCAP magic (it was finished)."""
    try:
        size = os.fstat(fp.fileno()).st_size
        if size < 2 * len(MCAP_MAGIC):
            return False
        return os.pread(fp.fileno(), len(MCAP_MAGIC), size - len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:  # pragma: no cover
        return False


_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")
#: Opcodes as plain ints for the hot loops (comparing with the IntEnum members costs more).
_OP_MESSAGE, _OP_CHUNK, _OP_FOOTER = int(Opcode.MESSAGE), int(Opcode.CHUNK), int(Opcode.FOOTER)
_OP_SCHEMA, _OP_CHANNEL = int(Opcode.SCHEMA), int(Opcode.CHANNEL)
#: Top-level records parsed with the mcap library (the rest are skipped; chunks are parsed
#: by :func:`_chunk_records`, message indexes are not needed for a sequential pass).
_MCAP_RECORDS = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                 Opcode.METADATA: Metadata, Opcode.STATISTICS: Statistics,
                 Opcode.DATA_END: DataEnd}


def _parse_record(opcode: int, body: bytes) -> Any:
    """One non-message record (Header, Schema, Channel, Metadata, Statistics, DataEnd) parsed
    by the mcap library, or None for a record type this reader does not need."""
    cls = _MCAP_RECORDS.get(opcode)
    if cls is None:
        return None
    return cls.read(ReadDataStream(BytesIO(body)))


def _chunk_records(body: bytes) -> bytes:
    """The decompressed, CRC-checked records of a Chunk record body (mcap's Chunk.read)."""
    chunk = Chunk.read(ReadDataStream(BytesIO(body)))
    data = chunk.data
    # ReadDataStream returns short reads silently: check the declared records length
    (records_len,) = struct.unpack_from("<Q", body, 32 + len(chunk.compression.encode()))
    if len(data) != records_len:
        raise ValueError("chunk records longer than the chunk")
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.decompress(data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(data)
    elif chunk.compression:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk decompresses to {len(data)} bytes, header says "
                         f"{chunk.uncompressed_size}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _read_records(src: _StrictInput, file: Path, rec: Recording, state: _FileState,
                  expected: dict[str, str], last_ns: dict[str, int]) -> bool:
    """Read the records after the magic; return True if the footer was reached.

    The hand-written top-level loop (see the module docstring for why): chunks and
    top-level messages go to :func:`_chunk_messages`, the other records the reader needs
    through the mcap library, message indexes and the rest are skipped.
    """
    read = src.read
    unpack_head = _RECORD_HEAD.unpack
    while True:
        head = read(9)
        opcode, length = unpack_head(head)
        body = read(length)
        if opcode == _OP_CHUNK:
            _chunk_messages(_chunk_records(body), file, rec, state, expected, last_ns)
        elif opcode == _OP_MESSAGE:
            _chunk_messages(head + body, file, rec, state, expected, last_ns)
        elif opcode == _OP_FOOTER:
            return True
        elif opcode in _MCAP_RECORDS:
            _handle(_parse_record(opcode, body), file, rec, state, expected)


def _chunk_messages(data: bytes, file: Path, rec: Recording, state: _FileState,
                    expected: dict[str, str], last_ns: dict[str, int]) -> None:
    """Handle a run of records (a decompressed chunk, or one top-level message record):
    the one place where messages are checked and decoded (the hot path)."""
    unpack_head = _RECORD_HEAD.unpack_from
    unpack_msg = _MESSAGE_HEAD.unpack_from
    channels = state.channels
    messages = rec.messages
    off, end = 0, len(data)
    count = 0
    end_ns = rec.end_ns
    try:
        while off < end:
            opcode, length = unpack_head(data, off)
            off += 9
            stop = off + length
            if stop > end:
                raise ValueError("record runs past the end of its chunk")
            if opcode == _OP_MESSAGE:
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
                if t > end_ns:
                    end_ns = t
                count += 1
                if decode is None:  # not selected, or its schema cannot be parsed
                    off = stop
                    continue
                try:
                    value = decode(data[off + 22:stop])
                except RecordingError as exc:
                    raise RecordingError(
                        f"corrupt message on {topic!r} at {t} ns in {file}: {exc}") from None
                messages[topic].append((t, value))
            elif opcode == _OP_SCHEMA or opcode == _OP_CHANNEL:
                _handle(_parse_record(opcode, data[off:stop]), file, rec, state, expected)
            off = stop
    finally:
        state.count += count
        rec.end_ns = end_ns


def _handle(record: Any, file: Path, rec: Recording, state: _FileState,
            expected: dict[str, str]) -> None:
    if isinstance(record, Schema):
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
        state.data_end = True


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
    rec.types[topic] = msg_type
    rec.channel_metadata.setdefault(topic, dict(channel.metadata))
    decode: Callable[[bytes], Any] | None
    if channel.message_encoding != "cdr":
        decode = bytes
    elif msg_type in DECODERS:
        decode = DECODERS[msg_type]
    else:  # built once per schema, also for channels not selected (to say which are skipped)
        decode = state.decoders.get(schema.id)
        if decode is None and schema.id not in state.decoders:
            try:
                decode = _generic_decoder(schema)
            except Exception as exc:  # mcap_ros2 cannot parse the schema text
                state.bad_schemas[schema.id] = (
                    f"its schema {schema.name!r} ({schema.encoding}) cannot be parsed: "
                    f"{_first_line(exc)}")
            state.decoders[schema.id] = decode
        if decode is None:
            rec.skipped.setdefault(topic, state.bad_schemas[schema.id])
    if state.wanted is not None and not state.wanted(topic):
        decode = None  # listed, not decoded
    elif decode is not None:
        rec.messages.setdefault(topic, [])
    state.channels[channel.id] = (topic, decode)


def _generic_decoder(schema: Schema) -> Callable[[bytes], Any]:
    """mcap_ros2 decoder for CDR types other than the ones decoded here (raw bytes if absent).
    Raises whatever mcap_ros2 raises for a schema it cannot parse."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:  # pragma: no cover
        return bytes
    import contextlib

    # mcap_ros2's vendored parser prints "Error with: ..." before raising: keep it quiet
    with contextlib.redirect_stdout(io.StringIO()):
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
