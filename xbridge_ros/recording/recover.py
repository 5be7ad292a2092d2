"""Repairing a recording cut short (writer killed, disk full): ``xbridge recover RUN``.

A killed writer leaves an MCAP file without its summary, footer and end magic (and, for a
bag directory, without ``metadata.yaml``): :func:`~xbridge_ros.recording.read_recording`
reads it, but rosbags ("File end magic is invalid"), ``ros2 bag`` and other tools do not.
:func:`recover_recording` rewrites each file with every record up to its last complete
chunk (schemas, channels, metadata records, messages copied byte for byte with their log and
publish times and sequence numbers), then a summary, footer and end magic, and writes the bag
directory's ``metadata.yaml`` (and the embedded ``rosbag2`` record), so every tool opens it.

The pass uses the ``mcap`` library's :class:`~mcap.stream_reader.StreamReader` (speed does
not matter here) over an input that reports a short read as the cut, and its
:class:`~mcap.writer.Writer`. A file is replaced atomically (written beside it, then renamed);
the partial chunk at the cut, unreadable by any tool, is dropped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import RecordingError
from .reader import MCAP_MAGIC, _mcap_files, _StrictInput, _Truncated
from .rosbag2_yaml import bag_metadata, dump_yaml

__all__ = ["RecoveredFile", "RecoveryReport", "recover_recording"]


@dataclass
class RecoveredFile:
    """What :func:`recover_recording` did to one ``.mcap`` file."""

    path: Path
    messages: int
    """Messages kept (all of the complete chunks)."""
    was_complete: bool
    """True if the file already had its footer (left as it was)."""
    dropped_bytes: int = 0
    """Bytes after the last complete record (the cut partial chunk), dropped."""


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
        RecordingError: not a recording, or damage other than a cut (one line).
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


def _recover_file(file: Path) -> tuple[RecoveredFile, dict[int, dict[str, Any]]]:
    """Rewrite one file if it has no footer; its per-channel statistics."""
    import yaml
    from mcap.exceptions import McapError
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    try:
        fp = open(file, "rb")
    except OSError as exc:
        raise RecordingError(f"cannot open {file}: {exc.strerror}") from None
    tmp = file.with_name(file.name + ".recovering")
    out = None
    topics: dict[int, dict[str, Any]] = {}
    with fp:
        if fp.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"not an MCAP file: {file} (bad magic or empty)")
        fp.seek(0)
        src = _StrictInput(fp, 0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        complete = False
        good_pos = len(MCAP_MAGIC)
        records = []
        try:
            data_end = False
            for record in StreamReader(src, validate_crcs=True).records:
                if isinstance(record, Footer):
                    complete = True
                    break
                if data_end:  # the summary section: rebuilt by the writer
                    continue
                records.append(record)
                data_end = isinstance(record, DataEnd)
                good_pos = src.pos
        except _Truncated:
            pass
        except (McapError, ValueError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise RecordingError(f"cannot recover {file}: damaged near byte {src.pos} "
                                 f"(not a cut): {msg}") from None
        size = os.fstat(fp.fileno()).st_size
    count = 0
    try:
        out = open(tmp, "wb")
        w = Writer(out, compression=CompressionType.ZSTD, enable_crcs=True)
        w.start(profile="ros2", library="xbridge_ros.recording.recover")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for r in records:
            if isinstance(r, Schema):
                schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                if r.id in channel_ids:
                    continue
                channels[r.id] = r
                s = schemas.get(r.schema_id)
                if r.schema_id and s is None:
                    raise RecordingError(f"cannot recover {file}: channel {r.topic!r} has "
                                         f"an unknown schema")
                if r.schema_id and r.schema_id not in schema_ids:
                    schema_ids[r.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                channel_ids[r.id] = w.register_channel(r.topic, r.message_encoding,
                                                       schema_ids.get(r.schema_id, 0),
                                                       dict(r.metadata))
                qos_text = r.metadata.get("offered_qos_profiles", "")
                try:
                    qos = yaml.safe_load(qos_text) if qos_text else []
                except yaml.YAMLError:
                    qos = []
                topics[r.id] = {"name": r.topic, "type": s.name if s else "",
                                "qos": qos if isinstance(qos, list) else [],
                                "hash": r.metadata.get("topic_type_hash", ""), "count": 0,
                                "first_ns": -1, "last_ns": -1}
            elif isinstance(r, Message):
                if r.channel_id not in channel_ids:
                    raise RecordingError(f"cannot recover {file}: message on unknown "
                                         f"channel {r.channel_id}")
                w.add_message(channel_ids[r.channel_id], r.log_time, r.data, r.publish_time,
                              r.sequence)
                t = topics[r.channel_id]
                if t["count"] == 0:
                    t["first_ns"] = r.log_time
                t["last_ns"] = max(t["last_ns"], r.log_time)
                t["count"] += 1
                count += 1
            elif isinstance(r, Metadata) and r.name != "rosbag2":
                w.add_metadata(r.name, dict(r.metadata))
        if complete:
            out.close()
            tmp.unlink()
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
    except BaseException:
        if out is not None:
            out.close()
        tmp.unlink(missing_ok=True)
        raise
    return RecoveredFile(file, count, False, dropped_bytes=size - good_pos), topics
