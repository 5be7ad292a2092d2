"""Appending messages to an ``mcap.writer.Writer`` at a fraction of its per-message cost.

``Writer.add_message`` builds a ``Message`` record object and writes it field by field
(five ``struct.pack`` calls and two seeks), and at the end of each chunk its message index
writes two ``struct.pack`` calls per message: about 6 us of Python per message here. A
recording of a 1 kHz muscle writes 6 000 messages a second of its own and, in a command
flood, every command too, on a thread that competes with the tick thread for the GIL.

:func:`message_adder` returns a function with ``add_message``'s arguments that does the
same bookkeeping (the writer's statistics, the chunk's times and message index, the chunk
size check) and writes each record in one call; the chunk's message indexes are packed in
one call each. The bytes written are the same as ``add_message``'s (a test holds them
equal). This reads the writer's private state, so it is checked once: if the installed
mcap does not have the state this module knows (mcap 1.x), the writer's own
``add_message`` is returned instead, slower and correct.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from io import BytesIO
from itertools import chain

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

__all__ = ["message_adder"]

#: opcode, record length, channel id, sequence, log time, publish time (MCAP "Message")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = _MESSAGE_HEAD.size - 9  # the record's fields before its data, bytes
_MESSAGE = int(Opcode.MESSAGE)

AddMessage = Callable[[int, int, bytes, int, int], None]


class PackedMessageIndex(MessageIndex):
    """A chunk's message index that writes its entries in one ``struct.pack`` call (the
    same bytes as :class:`mcap.records.MessageIndex`)."""

    def write(self, stream: RecordBuilder) -> None:
        n = len(self.records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(n * 16)
        stream.write(struct.pack(f"<{2 * n}Q", *chain.from_iterable(self.records)))
        stream.finish_record()


def message_adder(writer: Writer) -> AddMessage:
    """``add(channel_id, log_time, data, publish_time, sequence)`` for ``writer``: the fast
    path of the module docstring, or ``writer.add_message`` where the installed mcap's
    writer state is not the one this module knows."""
    try:
        stats = writer._Writer__statistics  # type: ignore[attr-defined]
        chunk = writer._Writer__chunk_builder  # type: ignore[attr-defined]
        chunk_size = int(writer._Writer__chunk_size)  # type: ignore[attr-defined]
        finalize = writer._Writer__maybe_finalize_chunk  # type: ignore[attr-defined]
        known = (type(chunk) is ChunkBuilder and isinstance(chunk.record_writer, RecordBuilder)
                 and isinstance(chunk.record_writer._buffer, BytesIO)
                 and all(hasattr(stats, a) for a in (
                     "message_count", "message_start_time", "message_end_time",
                     "channel_message_counts"))
                 and all(hasattr(chunk, a) for a in (
                     "message_indices", "message_start_time", "message_end_time",
                     "num_messages")))
    except (AttributeError, TypeError, ValueError):
        known = False
    if not known:
        return writer.add_message
    counts = stats.channel_message_counts
    records = chunk.record_writer
    pack = _MESSAGE_HEAD.pack
    indices = chunk.message_indices

    def add(channel_id: int, log_time: int, data: bytes, publish_time: int,
            sequence: int = 0) -> None:
        # the order of Writer.add_message, then ChunkBuilder.add_message
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        counts[channel_id] += 1
        stats.message_count += 1
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = indices.get(channel_id)
        if index is None:
            index = indices[channel_id] = PackedMessageIndex(channel_id=channel_id, records=[])
        buf = records._buffer  # a new BytesIO after each chunk
        index.records.append((log_time, buf.tell()))
        chunk.num_messages += 1
        buf.write(pack(_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time,
                       publish_time) + data)
        if buf.tell() > chunk_size:
            finalize()

    return add
