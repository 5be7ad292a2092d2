"""Repairing a recording cut short (writer killed, disk full): ``xbridge recover RUN``.

A killed writer leaves an MCAP file without its summary, footer and end magic (and, for a
bag directory, without ``metadata.yaml``): :func:`~xbridge_ros.recording.read_recording`
reads it, but rosbags ("File end magic is invalid"), ``ros2 bag`` and other tools do not.
:func:`recover_recording` rewrites each file with every record up to its last complete
chunk (schemas, channels, metadata records, messages copied byte for byte with their log and
publish times and sequence numbers), then a summary, footer and end magic, and writes the bag
directory's ``metadata.yaml`` (and the embedded ``rosbag2`` record), so every tool opens it.

* **A consistent cut.** A chunk can end inside a tick: the tick's applied record and some
  of its outputs made it, the others did not. In a muscle_node recording (metadata record
  ``xbridge``) every message logged after the last tick whose outputs are all there is
  dropped, on every channel, so the recovered file holds whole ticks only and
  ``xbridge replay --verify`` accepts it (it is complete now, so it must add up).
* **Bounded memory.** Two streaming passes over the file, one chunk in memory at a time:
  the first finds the last complete record and the per-channel log times (for the cut),
  the second copies. A multi-gigabyte recording needs the memory of one chunk.
* **Never under a running writer.** :class:`~xbridge_ros.recording.RecordingWriter`
  holds an exclusive ``flock`` on its file while it is open; recover takes the same lock
  (non-blocking) and refuses a file that a live recorder is still writing (rewriting it
  would lose what the recorder goes on writing into the replaced file).
* **One line for everything else**: a file that is damaged (not cut: a CRC mismatch, a
  chunk that does not decompress) is refused and says where; a file without one complete
  message (a stub) has nothing to recover and is refused as well.

A file is replaced atomically (written beside it, then renamed); the partial chunk at the
cut, unreadable by any tool, is dropped.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import RecordingError
from .reader import (
    _MCAP_RECORDS,
    _MESSAGE_HEAD,
    _OP_CHANNEL,
    _OP_CHUNK,
    _OP_FOOTER,
    _OP_MESSAGE,
    _OP_SCHEMA,
    _RECORD_HEAD,
    MCAP_MAGIC,
    _chunk_records,
    _first_line,
    _mcap_files,
    _parse_record,
    _StrictInput,
    _Truncated,
)
from .rosbag2_yaml import bag_metadata, dump_yaml
from .writer import lock_for_writing

__all__ = ["RecoveredFile", "RecoveryReport", "lock_for_writing", "recover_recording"]


@dataclass
class RecoveredFile:
    """What :func:`recover_recording` did to one ``.mcap`` file."""

    path: Path
    messages: int
    """Messages kept (all of the complete chunks, up to the last whole tick)."""
    was_complete: bool
    """True if the file already had its footer (left as it was)."""
    dropped_bytes: int = 0
    """Bytes after the last complete record (the cut partial chunk), dropped."""
    dropped_messages: int = 0
    """Complete messages dropped after the last whole tick (the incomplete last tick)."""


@dataclass
class RecoveryReport:
    """The outcome of :func:`recover_recording`."""

    path: Path
    files: list[RecoveredFile] = field(default_factory=list)
    metadata_yaml: Path | None = None
    """The ``metadata.yaml`` written (bag directories), or None."""

    def summary(self) -> str:
        """One line for the CLI."""
        fixed = [f for f in self.files if not f.was_complete]
        kept = sum(f.messages for f in self.files)
        parts = [f"{len(fixed)} of {len(self.files)} file(s) rewritten"
                 f" ({sum(f.dropped_bytes for f in fixed)} bytes of a cut chunk dropped)"
                 if fixed else "every file already complete",
                 f"{kept} messages"]
        tail = sum(f.dropped_messages for f in fixed)
        if tail:
            parts.append(f"{tail} messages of the incomplete last tick dropped")
        if self.metadata_yaml is not None:
            parts.append(f"wrote {self.metadata_yaml}")
        return f"recovered {self.path}: " + ", ".join(parts)


def recover_recording(path: str | os.PathLike[str]) -> RecoveryReport:
    """Make a recording cut short (no footer) readable by every MCAP/rosbag2 tool.

    Args:
        path: a ``.mcap`` file or a rosbag2 bag directory (``RUN/`` with ``RUN_*.mcap``).

    Returns:
        A :class:`RecoveryReport`. Complete files are left untouched; a bag directory
        always gets a (re)written ``metadata.yaml`` describing its files.

    Raises:
        RecordingError: not a recording, still being written, nothing to recover, or
            damage other than a cut (one line).
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in _mcap_files(path) if p.name.endswith(".mcap"))
        if not files:
            raise RecordingError(f"no .mcap file to recover in {path} (compressed bag files "
                                 f"are not rewritten)")
    else:
        files = _mcap_files(path)
    report = RecoveryReport(path)
    stats: list[dict[str, Any]] = []
    for file in files:
        rf, topics = _recover_file(file)
        report.files.append(rf)
        stats.append({"path": file.name, "topics": topics})
    if path.is_dir():
        meta = _bag_info(stats)
        text = dump_yaml({"rosbag2_bagfile_information": meta}) + "\n"
        target = path / "metadata.yaml"
        tmp = target.with_name("metadata.yaml.tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, target)
        except OSError as exc:
            raise RecordingError(f"cannot write {target}: {exc.strerror}") from None
        report.metadata_yaml = target
    return report


def _bag_info(stats: list[dict[str, Any]]) -> dict[str, Any]:
    merged: dict[str, dict[str, Any]] = {}
    files = []
    for f in stats:
        fcount, ffirst, flast = 0, None, -1
        for t in f["topics"].values():
            m = merged.setdefault(t["name"], {**t, "count": 0, "first_ns": -1, "last_ns": -1})
            if t["count"]:
                m["first_ns"] = t["first_ns"] if m["count"] == 0 else min(m["first_ns"],
                                                                          t["first_ns"])
                m["last_ns"] = max(m["last_ns"], t["last_ns"])
                m["count"] += t["count"]
                fcount += t["count"]
                ffirst = t["first_ns"] if ffirst is None else min(ffirst, t["first_ns"])
                flast = max(flast, t["last_ns"])
        files.append({"path": f["path"], "count": fcount, "first_ns": ffirst or 0,
                      "last_ns": flast if fcount else 0})
    return bag_metadata(list(merged.values()), files)


#: Longest top-level record that is taken for a record cut short, not damage, bytes.
_MAX_RECORD = 1 << 40

# A record of the walk: ("message", (channel, sequence, log time, publish time, data)),
# ("record", a parsed Schema / Channel / Metadata / DataEnd...), ("footer", None).
_Item = tuple[str, Any]


def _walk(src: _StrictInput, stop_at: int | None = None) -> Iterator[_Item]:
    """The records of an MCAP file after its magic, chunks opened one at a time. With
    ``stop_at``, the walk ends at that byte (the end of the last complete record)."""
    read = src.read
    unpack_head = _RECORD_HEAD.unpack
    unpack_from = _RECORD_HEAD.unpack_from
    unpack_msg = _MESSAGE_HEAD.unpack_from
    while stop_at is None or src.pos < stop_at:
        head = read(9)
        opcode, length = unpack_head(head)
        if not 0 < opcode < 0x10 and opcode < 0x80:  # reserved opcodes: not MCAP's
            raise ValueError(f"reserved record opcode 0x{opcode:02x}")
        if length > _MAX_RECORD:  # no writer makes these: a damaged length, not a cut
            raise ValueError(f"implausible record length {length}")
        body = read(length)
        if opcode == _OP_FOOTER:
            yield "footer", None
            return
        if opcode == _OP_MESSAGE:
            ch, seq, t, pub = unpack_msg(body, 0)
            yield "message", (ch, seq, t, pub, body[22:])
        elif opcode == _OP_CHUNK:
            data = _chunk_records(body)
            off, end = 0, len(data)
            while off < end:
                op, n = unpack_from(data, off)
                off += 9
                stop = off + n
                if stop > end:
                    raise ValueError("record runs past the end of its chunk")
                if op == _OP_MESSAGE:
                    ch, seq, t, pub = unpack_msg(data, off)
                    yield "message", (ch, seq, t, pub, data[off + 22:stop])
                elif op == _OP_SCHEMA or op == _OP_CHANNEL:
                    yield "record", _parse_record(op, data[off:stop])
                off = stop
        elif opcode in _MCAP_RECORDS:
            yield "record", _parse_record(opcode, body)


@dataclass
class _Scan:
    """What the first pass found."""

    complete: bool = False
    good_pos: int = len(MCAP_MAGIC)
    topics: dict[int, str] = field(default_factory=dict)  # channel id -> topic
    last_ns: dict[int, int] = field(default_factory=dict)  # channel id -> last log time
    messages: int = 0
    xbridge: dict[str, str] | None = None


def _damaged(file: Path, pos: int, exc: BaseException | str) -> RecordingError:
    why = exc if isinstance(exc, str) else _first_line(exc)
    return RecordingError(f"cannot recover {file}: damaged near byte {pos} (not a cut: "
                          f"{why}); recover repairs recordings cut short only")


def _ends_with_magic(fp: Any) -> bool:
    size = os.fstat(fp.fileno()).st_size
    return size >= 2 * len(MCAP_MAGIC) and os.pread(
        fp.fileno(), len(MCAP_MAGIC), size - len(MCAP_MAGIC)) == MCAP_MAGIC


def _scan(file: Path, fp: Any) -> _Scan:
    """The first pass. A cut ends the scan at the last complete record; damage after a
    complete data section (summary, footer) too (the data is all there: it is rewritten);
    damage inside the data section is refused."""
    from mcap.records import Channel, DataEnd, Metadata

    fp.seek(len(MCAP_MAGIC))
    src = _StrictInput(fp, len(MCAP_MAGIC))
    scan = _Scan()
    data_end = False
    try:
        for kind, item in _walk(src):
            if kind == "footer":
                scan.complete = True
                break
            if data_end:  # the summary section: rebuilt by the writer
                continue
            if kind == "message":
                scan.last_ns[item[0]] = max(scan.last_ns.get(item[0], -1), item[2])
                scan.messages += 1
            elif isinstance(item, Channel):
                scan.topics.setdefault(item.id, item.topic)
            elif isinstance(item, Metadata) and item.name == "xbridge":
                scan.xbridge = dict(item.metadata)
            elif isinstance(item, DataEnd):
                data_end = True
            # (a chunk's records all end at the chunk's end: good after its last one)
            scan.good_pos = src.pos
    except _Truncated:
        if not data_end and _ends_with_magic(fp):  # finished, then damaged: no cut
            raise _damaged(file, src.pos, "a record runs past the end of the file, which "
                           "ends like a finished recording") from None
    except RecordingError:
        raise
    except Exception as exc:  # CRC mismatch, bad zstd frame, nonsense lengths, ...
        if not data_end:
            raise _damaged(file, src.pos, exc) from None
    return scan


def _cut_ns(scan: _Scan) -> int | float:
    """The log time after which everything is dropped: the last tick whose outputs are all
    in the file (infinite where the file is no muscle_node recording or has no outputs)."""
    meta = scan.xbridge
    if not meta:
        return math.inf
    names: set[str] = set()
    for key in ("output_topics", "state_topics"):
        try:
            value = json.loads(meta.get(key) or "{}")
        except ValueError:
            continue
        if isinstance(value, dict):
            names.update(str(v) for v in value.values())
    per_tick = [cid for cid, topic in scan.topics.items() if topic in names]
    if not per_tick:
        return math.inf
    return min(scan.last_ns.get(cid, -1) for cid in per_tick)


def _recover_file(file: Path) -> tuple[RecoveredFile, dict[int, dict[str, Any]]]:
    """Rewrite one file if it has no footer; its per-channel statistics."""
    try:
        fp = open(file, "rb")
    except OSError as exc:
        raise RecordingError(f"cannot open {file}: {exc.strerror}") from None
    with fp:
        if fp.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"not an MCAP file: {file} (bad magic or empty)")
        lock_for_writing(fp, file)  # refuse a file a live recorder writes; held till done
        scan = _scan(file, fp)
        size = os.fstat(fp.fileno()).st_size
        if not scan.complete and scan.messages == 0:
            raise RecordingError(
                f"nothing to recover in {file}: it holds no complete message ({size} bytes; "
                f"the recorder stopped before its first chunk reached the disk)")
        cut = math.inf if scan.complete else _cut_ns(scan)
        if cut < 0:
            raise RecordingError(
                f"nothing to recover in {file}: no tick with all its outputs is in it")
        return _rewrite(file, fp, scan, cut, size)


def _rewrite(file: Path, fp: Any, scan: _Scan, cut: int | float, size: int
             ) -> tuple[RecoveredFile, dict[int, dict[str, Any]]]:
    """The second pass: copy up to the cut into a new file (or, for a complete file,
    only count), and replace the file with it."""
    import yaml
    from mcap.records import Channel, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    from .fast_mcap import message_adder

    tmp = file.with_name(file.name + ".recovering")
    out = None
    topics: dict[int, dict[str, Any]] = {}
    count = dropped = 0
    try:
        w: Writer | None = None
        add: Callable[..., None] | None = None
        if not scan.complete:
            out = open(tmp, "wb")
            w = Writer(out, compression=CompressionType.ZSTD, enable_crcs=True)
            w.start(profile="ros2", library="xbridge_ros.recording.recover")
            add = message_adder(w)
        schemas: dict[int, Schema] = {}
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        fp.seek(len(MCAP_MAGIC))
        src = _StrictInput(fp, len(MCAP_MAGIC))
        for kind, r in _walk(src, stop_at=None if scan.complete else scan.good_pos):
            if kind == "footer":
                break
            if kind == "message":
                ch, seq, t, pub, data = r
                out_id = channel_ids.get(ch)
                if out_id is None:
                    raise RecordingError(f"cannot recover {file}: message on unknown "
                                         f"channel {ch}")
                if t > cut:
                    dropped += 1
                    continue
                if add is not None:
                    add(out_id, t, data, pub, seq)
                st = topics[ch]
                if st["count"] == 0:
                    st["first_ns"] = t
                st["last_ns"] = max(st["last_ns"], t)
                st["count"] += 1
                count += 1
            elif isinstance(r, Schema):
                schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                if r.id in channel_ids:
                    continue
                s = schemas.get(r.schema_id)
                if r.schema_id and s is None:
                    raise RecordingError(f"cannot recover {file}: channel {r.topic!r} has "
                                         f"an unknown schema")
                if w is not None:
                    if r.schema_id and r.schema_id not in schema_ids:
                        schema_ids[r.schema_id] = w.register_schema(s.name, s.encoding,
                                                                    s.data)
                    channel_ids[r.id] = w.register_channel(
                        r.topic, r.message_encoding, schema_ids.get(r.schema_id, 0),
                        dict(r.metadata))
                else:
                    channel_ids[r.id] = r.id
                qos_text = r.metadata.get("offered_qos_profiles", "")
                try:
                    qos = yaml.safe_load(qos_text) if qos_text else []
                except yaml.YAMLError:
                    qos = []
                topics[r.id] = {"name": r.topic, "type": s.name if s else "",
                                "qos": qos if isinstance(qos, list) else [],
                                "hash": r.metadata.get("topic_type_hash", ""), "count": 0,
                                "first_ns": -1, "last_ns": -1}
            elif isinstance(r, Metadata) and r.name != "rosbag2" and w is not None:
                w.add_metadata(r.name, dict(r.metadata))
        if w is None:
            return RecoveredFile(file, count, True), topics
        meta = bag_metadata(list(topics.values()), [{
            "path": file.name, "count": count,
            "first_ns": min((t["first_ns"] for t in topics.values() if t["count"]), default=0),
            "last_ns": max((t["last_ns"] for t in topics.values() if t["count"]), default=0)}])
        w.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(meta) + "\n"})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
        out.close()
        os.replace(tmp, file)
    except OSError as exc:
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"cannot rewrite {file}: {exc.strerror or exc}") from None
    except _Truncated:  # pragma: no cover - the first pass found this byte complete
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"cannot recover {file}: it changed while being read") from None
    except RecordingError:
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise
    except Exception as exc:  # damage the first pass did not see: the file changed
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise _damaged(file, src.pos, exc) from None
    except BaseException:
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise
    return RecoveredFile(file, count, False, dropped_bytes=size - scan.good_pos,
                         dropped_messages=dropped), topics
