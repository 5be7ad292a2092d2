"""recording.fast_mcap: the fast message path writes the bytes of mcap's own add_message."""

from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from xbridge_ros.recording import fast_mcap
from xbridge_ros.recording.fast_mcap import PackedMessageIndex, message_adder


def _file(fast: bool, messages, chunk_size: int, compression: CompressionType) -> bytes:
    out = io.BytesIO()
    w = Writer(out, chunk_size=chunk_size, compression=compression)
    w.start(profile="ros2", library="test")
    sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
    for topic in ("/a", "/b", "/c"):
        w.register_channel(topic, "cdr", sid)
    add = message_adder(w) if fast else w.add_message
    for i, (ch, t, data) in enumerate(messages):
        add(ch, t, data, t + 7, i & 0xFFFFFFFF)
        if i == len(messages) // 2:
            w.flush()  # a chunk closed by hand in the middle, as the recorder's flushes do
    w.finish()
    return out.getvalue()


def _messages(seed: int, n: int):
    rng = random.Random(seed)
    t = 10**18
    out = []
    for _ in range(n):
        t += rng.choice((0, 1, 1000, 10**6))  # equal and increasing log times
        size = rng.choice((0, 12, 12, 12, 40, 3000))
        out.append((rng.randint(1, 3), t - rng.choice((0, 0, 5)), rng.randbytes(size)))
    return out


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
@pytest.mark.parametrize("chunk_size", [1, 4096, 1024 * 1024])
def test_the_fast_path_writes_the_bytes_of_add_message(chunk_size, compression):
    msgs = _messages(chunk_size, 3000)
    fast = _file(True, msgs, chunk_size, compression)
    assert fast == _file(False, msgs, chunk_size, compression)
    # and a reader finds every message, by its index too
    r = make_reader(io.BytesIO(fast))
    got = [(c.id, m.log_time, m.data) for _, c, m in r.iter_messages(log_time_order=False)]
    assert got == msgs
    assert r.get_summary().statistics.message_count == len(msgs)


def test_the_fast_path_is_the_one_taken_with_this_mcap():
    w = Writer(io.BytesIO())
    w.start()
    add = message_adder(w)
    assert add != w.add_message
    w.register_channel("/a", "cdr", 0)
    add(1, 5, b"x", 5, 1)
    assert isinstance(w._Writer__chunk_builder.message_indices[1], PackedMessageIndex)
    w.finish()


def test_a_writer_without_the_known_state_gets_its_own_add_message(monkeypatch):
    w = Writer(io.BytesIO(), use_chunking=False)  # no chunk builder: not the known state
    assert message_adder(w) == w.add_message

    class Other:  # another writer class (e.g. a future mcap), no private state
        def add_message(self, *args):
            pass
    o = Other()
    assert message_adder(o) == o.add_message
    monkeypatch.setattr(fast_mcap, "ChunkBuilder", type("Renamed", (), {}))
    w = Writer(io.BytesIO())
    assert message_adder(w) == w.add_message

