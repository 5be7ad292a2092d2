"""ROS-free MCAP recording and reading for xbridge_ros: one concern per module.

:mod:`.errors` (:class:`RecordingError`, the root of every error here), :mod:`.msgdefs`
(message types and ``ros2msg`` schemas), :mod:`.cdr` (encoding), :mod:`.qos` (offered QoS
profiles), :mod:`.rosbag2_yaml` (rosbag2's YAML texts), :mod:`.writer`
(:class:`RecordingWriter`), :mod:`.reader` (:func:`read_recording`), :mod:`.recorder` (the
muscle loop's recorder and the ``xbridge`` metadata), :mod:`.scripted` (a recording made
without ROS).

The node records its run with :class:`RecordingWriter`; ``xbridge replay`` (and tests) read it
back with :func:`read_recording`. Nothing here imports rclpy.

File format
-----------
* MCAP, profile ``ros2``, message encoding ``cdr``, schema encoding ``ros2msg``. Schema texts are
  read from the package's ``msg_defs/`` directory (see :func:`msg_defs_dir`); a type with nested
  types carries the dependency definitions after an 80-character ``=`` separator line and a
  ``MSG: pkg/Type`` line, as rosbag2 and Foxglove write them.
* Each channel carries ``offered_qos_profiles`` (rosbag2 YAML text; default reliable / volatile /
  keep-last depth 10) and ``topic_type_hash`` metadata.
* On close, a metadata record named ``rosbag2`` with key ``serialized_metadata`` (the rosbag2
  bag-metadata YAML, version 9) is written, like the rosbag2 MCAP storage plugin does.
* Caller-supplied metadata records (e.g. ``xbridge``: parameter JSON, package version, dt) are
  written and flushed to the OS at open time, so they survive a crash.
* All times (log/publish times, durations) are integer nanoseconds on the caller's clock.

On-disk layout
--------------
``layout="bag"`` (the default for a path that does not end in ``.mcap``) writes the rosbag2
directory layout ``RUN/RUN_0.mcap`` plus ``RUN/metadata.yaml`` (written at close). This is what
``ros2 bag record`` produces, so ``ros2 bag info RUN`` / ``ros2 bag play RUN`` work on it, and so
do rosbags' directory reader and Foxglove (open ``RUN_0.mcap``). rosbag2 only opens a *directory*
that has ``metadata.yaml``; a bare ``.mcap`` it opens as a single storage file.
``layout="file"`` (the default for a ``*.mcap`` path) writes only that file; ``ros2 bag info
FILE.mcap``, rosbags and Foxglove read it directly (the embedded ``rosbag2`` record carries the
bag metadata). After a crash there is no ``metadata.yaml``: :func:`read_recording` still reads the
directory (it globs ``*.mcap``); for rosbag2 tools, run ``mcap recover`` or ``ros2 bag reindex``.

Crash safety
------------
Messages are buffered in the current MCAP chunk. At least every ``flush_interval_s`` seconds of
wall time (checked on every write, and by :meth:`RecordingWriter.maybe_flush`) the chunk is
finalized and the Python file buffer is flushed to the OS, so a SIGKILLed process leaves a file
that is readable up to its last complete chunk (``fsync=True`` additionally asks the OS to put
it on disk). :func:`read_recording` reads such a file with a streaming, non-seeking pass and
reports ``truncated=True``. :meth:`RecordingWriter.close` is idempotent and may be called from a
signal handler, even one that interrupts a write in progress (the close is then finished as soon
as that write returns).
"""

from __future__ import annotations

from .cdr import (
    decode_bool,
    decode_float64,
    decode_float64_multi_array,
    encode_bool,
    encode_float64,
    encode_float64_multi_array,
)
from .errors import (
    RecordingError,
)
from .msgdefs import (
    BOOL,
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    SUPPORTED_TYPES,
    TYPE_HASHES,
    msg_defs_dir,
    schema_text,
)
from .qos import (
    DEFAULT_QOS_PROFILE,
    qos_profile,
    qos_profile_from_rclpy,
    qos_profiles_yaml,
)
from .reader import (
    Recording,
    read_recording,
    require_channels,
)
from .writer import (
    RecordingWriter,
)

__all__ = [
    "BOOL",
    "DEFAULT_QOS_PROFILE",
    "FLOAT64",
    "FLOAT64_MULTI_ARRAY",
    "SUPPORTED_TYPES",
    "TYPE_HASHES",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "decode_bool",
    "decode_float64",
    "decode_float64_multi_array",
    "encode_bool",
    "encode_float64",
    "encode_float64_multi_array",
    "msg_defs_dir",
    "qos_profile",
    "qos_profile_from_rclpy",
    "qos_profiles_yaml",
    "read_recording",
    "require_channels",
    "schema_text",
]
