"""``xbridge demo``: the virtual muscle driven through ROS 2 topics, recorded and checked.

The main job of the README. It starts two ROS 2 processes, ``muscle_node`` (recording to
``OUT/recording``, a rosbag2-layout MCAP directory) and ``protocol_player`` (playing a named
protocol, ``demo`` by default, on the node's ``activation`` and ``length_cmd`` topics),
both in the namespace ``/xbridge_demo`` so they do not meet other muscles on the graph.
When the player has finished it stops the node with SIGINT (which closes the recording),
re-simulates the recording offline and verifies that it reproduces bit-identically
(``xbridge replay --verify``), and writes ``OUT/demo.csv`` (the published outputs) and
``OUT/demo.png`` (commands, length, force, bound fraction and slack against time). It
prints where they are. Units: s, nm, N m^-2.
"""

from __future__ import annotations

import argparse
import queue
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

from ..resources import find_executable
from .errors import UserError

NAMESPACE = "/xbridge_demo"
#: Seconds to wait for a process to start (the ROS wheels re-exec the interpreter once).
START_TIMEOUT_S = 60.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``xbridge demo``."""
    p = sub.add_parser(
        "demo", help="run muscle_node driven by protocol_player, record, verify and plot",
        description=__doc__.split("\n\n")[1])
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--protocol", default="demo",
                   help="named protocol from config/protocols, or a path (default demo)")
    p.add_argument("--publish-rate-hz", type=float, default=1000.0,
                   help="muscle_node tick rate, Hz (default 1000: one model step per tick)")
    p.add_argument("--stamped-lead-s", type=float, default=0.05,
                   help="send the protocol as stamped commands this long ahead of their "
                        "time, so that muscle_node applies them at their stamp and the "
                        "run is free of arrival jitter (default 0.05 s; 0 = plain "
                        "Float64 commands when due, as before)")
    p.add_argument("--rate-factor", type=float, default=1.0,
                   help="protocol_player speed factor (default 1: real time)")
    p.add_argument("--scenario", choices=("muscle", "hopping"), default="muscle",
                   help="muscle (default: the above) or hopping: the MuJoCo hopper "
                        "(body_node) in closed loop with muscle_node, recorded, re-run "
                        "offline and plotted (xbridge_ros.body.demo; default --out "
                        "out/demo_hopping)")
    p.add_argument("--duration-s", type=float, default=1.5,
                   help="hopping: simulated seconds (default 1.5)")
    p.set_defaults(func=run)


class _Process:
    """A child process whose merged output is collected line by line in a thread."""

    def __init__(self, name: str, argv: list[str], log_path: Path) -> None:
        self.name = name
        self.lines: queue.Queue[str] = queue.Queue()
        self._log = open(log_path, "w")  # noqa: SIM115 (closed in wait)
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            self.lines.put(line)

    def wait_for(self, text: str, timeout_s: float) -> None:
        """Wait until a line containing ``text`` appears; UserError if the process exits."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None:
                    raise UserError(f"{self.name} exited with status {self.proc.returncode} "
                                    f"before it was ready (see {self._log.name})") from None
                continue
            if text in line:
                return
        raise UserError(f"{self.name} was not ready after {timeout_s:.0f} s "
                        f"(see {self._log.name})")

    def wait(self, timeout_s: float) -> int:
        """Wait for the exit; kill after ``timeout_s``. Returns the exit status."""
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._thread.join(timeout=5)
        self._log.close()
        return rc

    def stop(self, timeout_s: float = 20.0) -> int:
        """SIGINT, then wait (kill after ``timeout_s``)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.wait(timeout_s)


def _protocol_duration_s(name: str) -> float:
    from ..core.protocols import expand, load_protocol

    e = expand(load_protocol(name))
    return float(e.t[-1] - e.t[0]) + float(e.dt_s)


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns 0 when the recording verified."""
    if getattr(args, "scenario", "muscle") == "hopping":
        from ..body.demo import run_hopping_demo

        out_dir = "out/demo_hopping" if args.out == "out/demo" else args.out
        return run_hopping_demo(out_dir, args.duration_s)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rec_dir = out / "recording"
    if rec_dir.exists():
        if not (rec_dir / "metadata.yaml").is_file() and not list(rec_dir.glob("*.mcap")):
            raise UserError(f"{rec_dir} exists and is not a recording; choose another --out")
        shutil.rmtree(rec_dir)
    try:
        duration = _protocol_duration_s(args.protocol)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        raise UserError(f"protocol {args.protocol!r}: {exc}") from None
    ns = ["--ros-args", "-r", f"__ns:={NAMESPACE}"]
    t0 = time.monotonic()
    print(f"xbridge demo: protocol {args.protocol!r} ({duration:.2f} s) through "
          f"{NAMESPACE}/activation and {NAMESPACE}/length_cmd", flush=True)
    node = _Process("muscle_node", [
        find_executable("muscle_node"), *ns,
        "-p", f"record_path:={rec_dir.resolve()}",
        "-p", f"publish_rate_hz:={float(args.publish_rate_hz)}"], out / "muscle_node.log")
    try:
        node.wait_for("muscle ready", START_TIMEOUT_S)
        player = _Process("protocol_player", [
            find_executable("protocol_player"), *ns,
            "-p", f"protocol:={args.protocol}",
            "-p", f"rate_factor:={float(args.rate_factor)}",
            "-p", f"stamped_lead_s:={float(args.stamped_lead_s)}"], out / "protocol_player.log")
        rc = player.wait(START_TIMEOUT_S + duration / args.rate_factor + 30.0)
        if rc != 0:
            raise UserError(f"protocol_player exited with status {rc} "
                            f"(see {out / 'protocol_player.log'})")
        time.sleep(0.2)  # let the last ticks publish before stopping
    finally:
        rc_node = node.stop()
    if rc_node != 0:
        raise UserError(f"muscle_node exited with status {rc_node} "
                        f"(see {out / 'muscle_node.log'})")
    wall = time.monotonic() - t0
    return _report(rec_dir, out, wall)


def _report(rec_dir: Path, out: Path, wall_s: float) -> int:
    from ..recording import RecordingError
    from ..replay import ReplayError, format_deviations, replay_file, verify

    try:
        rec, info, result = replay_file(rec_dir, verify_outputs=True)
        devs, note = verify(rec, info, result)
    except (RecordingError, ReplayError) as exc:
        raise UserError(str(exc)) from None
    csv_path, png_path = out / "demo.csv", out / "demo.png"
    _write_outputs(rec, csv_path, png_path)
    differing = sum(d.mismatches for d in devs)
    print(f"xbridge demo: ran {wall_s:.1f} s wall; recorded {rec.message_count} messages "
          f"in {result.n_ticks} ticks")
    print(f"  recording  {rec_dir}  (rosbag2 MCAP: ros2 bag info / Foxglove open it)")
    print(f"  outputs    {csv_path}")
    print(f"  plot       {png_path}")
    print(f"  logs       {out / 'muscle_node.log'}, {out / 'protocol_player.log'}")
    status = "bit-identical" if differing == 0 else f"{differing} outputs differ"
    print(f"  replay     re-simulated {result.steps} model steps offline ({result.backend}): "
          f"{status}{' (' + note + ')' if note else ''}")
    if differing:
        print("\n".join(format_deviations(devs)))
    return 0 if differing == 0 else 1


def _series(rec, suffix: str):
    import numpy as np

    for topic in rec.types:
        if topic == f"{NAMESPACE}/{suffix}" or topic.endswith(f"/{suffix}"):
            t = rec.times_ns(topic).astype(np.float64) * 1e-9
            return t, rec.values(topic).astype(np.float64)
    return np.empty(0), np.empty(0)


def _write_outputs(rec, csv_path: Path, png_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tf, force = _series(rec, "force")
    ta, act = _series(rec, "activation")
    tl, lcmd = _series(rec, "length_cmd")
    # time 0 = the first command the player sent (the node ticks from its start-up)
    firsts = [t[0] for t in (ta, tl) if t.size]
    t_start = min(firsts) if firsts else (tf[0] if tf.size else 0.0)
    keep = tf >= t_start - 0.2
    tf, force = tf[keep], force[keep]
    cols = {"force_N_per_m2": force}
    for name, suffix in (("bound_fraction", "bound_fraction"), ("slack", "slack"),
                         ("hs_length_nm", "hs_length")):
        t, v = _series(rec, suffix)
        cols[name] = v[-force.size:] if v.size >= force.size else np.full(force.size, np.nan)
    with open(csv_path, "w") as fp:
        fp.write("t_s," + ",".join(cols) + "\n")
        for i in range(force.size):
            fp.write(f"{tf[i] - t_start:.6f}," + ",".join(repr(float(c[i])) for c in
                                                        cols.values()) + "\n")
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(8, 9))
    ax[0].step(ta - t_start, act, where="post", label="activation (received)")
    ax[0].set_ylabel("activation")
    ax[1].step(tl - t_start, lcmd, where="post", label="length_cmd (received)")
    ax[1].plot(tf - t_start, cols["hs_length_nm"], label="hs_length (published)")
    ax[1].set_ylabel("length (nm)")
    ax[1].legend(loc="best", fontsize=8)
    ax[2].plot(tf - t_start, force, color="C3")
    ax[2].set_ylabel("force (N m$^{-2}$)")
    ax[3].plot(tf - t_start, cols["bound_fraction"], label="bound fraction")
    ax[3].fill_between(tf - t_start, 0, cols["slack"], step="post", alpha=0.3,
                       color="C7", label="slack")
    ax[3].set_ylabel("fraction")
    ax[3].set_xlabel("node clock time since the first command (s)")
    ax[3].legend(loc="best", fontsize=8)
    fig.suptitle("xbridge demo: muscle_node driven by protocol_player over ROS 2 topics")
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
