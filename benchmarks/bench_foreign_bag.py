"""Memory of protocol_player's bag source on a large foreign bag (a script, not a test).

Writes (once, with rosbags' writer, as ``ros2 bag record`` would) a rosbag2 MCAP bag of
``--images`` 500 kB sensor_msgs/Image messages plus ``--commands`` activation and length
commands, then measures in fresh subprocesses the peak RSS (VmHWM) and wall time of:

* :func:`xbridge_ros.ros.protocol_player.schedule_from_mcap` (what the player and
  ``xbridge simulate BAG`` load), with the xbridge_ros on ``PYTHONPATH`` or installed;
* a baseline in the same process state: importing the same modules and doing nothing.

Run it against another tree (e.g. the code before issue 17) with
``PYTHONPATH=/path/to/old/tree python benchmarks/bench_foreign_bag.py``.

Usage: ``source scripts/env.sh; python benchmarks/bench_foreign_bag.py [--images 500]
[--commands 20000] [--bag /tmp/xbridge_big_bag]``
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

MEASURE = """
import sys, time
t0 = time.perf_counter()
from xbridge_ros.ros.protocol_player import schedule_from_mcap
from xbridge_ros.recording import read_recording  # noqa: F401
if sys.argv[2] == "load":
    s = schedule_from_mcap(sys.argv[1])
    n = len(s)
else:
    n = 0
dt = time.perf_counter() - t0
hwm = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM"))
print(n, hwm, dt)
"""


def write_bag(path: Path, n_images: int, n_commands: int) -> None:
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    t0 = 1_700_000_000 * 10**9
    span = 60 * 10**9
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        act = w.add_connection("/arm/activation", "std_msgs/msg/Float64", typestore=store)
        length = w.add_connection("/arm/length_cmd", "std_msgs/msg/Float64", typestore=store)
        img = w.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=store)
        rng = np.random.default_rng(0)
        events = [(t0 + k * span // n_commands, 0, k) for k in range(n_commands)]
        events += [(t0 + k * span // n_images + 1, 1, k) for k in range(n_images)]
        for t, kind, k in sorted(events):
            if kind == 0:
                w.write(act, t, b"\x00\x01\x00\x00" + struct.pack("<d", (k % 100) / 100))
                w.write(length, t, b"\x00\x01\x00\x00" + struct.pack("<d", 1100 + k % 50))
            else:
                px = rng.integers(0, 255, 500_000, dtype=np.uint8)  # incompressible
                msg = Image(header=Header(stamp=Time(sec=k, nanosec=0), frame_id="cam"),
                            height=500, width=1000, encoding="mono8", is_bigendian=0,
                            step=1000, data=px)
                w.write(img, t, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image")))


def measure(bag: Path, mode: str) -> tuple[int, int, float]:
    out = subprocess.run([sys.executable, "-c", MEASURE, str(bag), mode], check=True,
                         capture_output=True, text=True, env=os.environ,
                         cwd="/").stdout.split()  # not the checkout: PYTHONPATH decides
    return int(out[0]), int(out[1]), float(out[2])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=500)
    ap.add_argument("--commands", type=int, default=20_000)
    ap.add_argument("--bag", default="/tmp/xbridge_big_bag")
    a = ap.parse_args()
    bag = Path(a.bag)
    if not (bag / "metadata.yaml").exists():
        t = time.perf_counter()
        write_bag(bag, a.images, a.commands)
        print(f"wrote {bag} in {time.perf_counter() - t:.1f} s")
    size = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
    _, base_kb, _ = measure(bag, "import")
    n, kb, dt = measure(bag, "load")
    print(f"bag {size:.0f} MB: {a.images} images of 500 kB, {2 * a.commands} commands")
    print(f"imports only:       peak RSS {base_kb / 1024:6.1f} MB")
    print(f"schedule_from_mcap: peak RSS {kb / 1024:6.1f} MB ({(kb - base_kb) / 1024:+.1f} MB "
          f"over the imports), {n} messages, {dt:.2f} s")


if __name__ == "__main__":
    main()
