"""``xbridge demo --scenario hopping``: the hopper closed loop over ROS 2, recorded and checked.

Starts ``muscle_node`` (mode mtu, rigid tendon, spindle, ``step_mode:=cosim``; the hopper
muscle of config/models/hopper_muscle.yaml) and ``body_node`` (the MuJoCo hopper driving
the muscle on the co-simulation step, ``coupling:=cosim``, docs/cosim.md; recording the
run to ``OUT/hopping.mcap``) in the namespace ``/xbridge_hop``,
waits for the body to finish, stops the muscle, re-runs the recording offline
(:func:`xbridge_ros.body.replay.replay_hopping`) and checks it step for step, and plots
``OUT/hopping_demo.png``. Units SI.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from .muscles import load_hopper_muscle, muscle_file, muscle_node_parameters_for, ros_args

NAMESPACE = "/xbridge_hop"
#: How the demo's body_node steps the muscle (body_node's ``coupling``).
COUPLING = "cosim"
START_TIMEOUT_S = 60.0


def _exe(name: str) -> str:
    from ..resources import find_executable

    return find_executable(name)


def run_hopping_demo(out_dir: str | Path, duration_s: float = 1.5) -> int:
    """Run the demo; 0 when the recording reproduces offline bit for bit."""
    from ..errors import UserError
    from .replay import replay_hopping

    if not (duration_s > 0):
        raise UserError(f"--duration-s={duration_s!r} must be > 0")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mcap = out / "hopping.mcap"
    if mcap.exists():
        mcap.unlink()
    m = load_hopper_muscle()
    print(f"xbridge demo hopping: {duration_s:g} s of the MuJoCo hopper in closed loop with "
          f"muscle_node over ROS 2 on the co-simulation step (namespace {NAMESPACE}; muscle "
          f"{m.source})", flush=True)
    ns = ["--ros-args", "-r", f"__ns:={NAMESPACE}"]
    mlog, blog = out / "muscle_node.log", out / "body_node.log"
    t0 = time.monotonic()
    with open(mlog, "w") as mf:
        muscle = subprocess.Popen([_exe("muscle_node"), *ns,
                                   *ros_args(muscle_node_parameters_for(
                                       COUPLING, m, 1e-3, muscle_file()))],
                                  stdout=mf, stderr=subprocess.STDOUT)
        try:
            with open(blog, "w") as bf:
                body = subprocess.run(
                    [_exe("body_node"), *ns, "-p", f"coupling:={COUPLING}",
                     "-p", f"duration_s:={float(duration_s)!r}",
                     "-p", f"record_path:={mcap.resolve()}"],
                    stdout=bf, stderr=subprocess.STDOUT,
                    timeout=START_TIMEOUT_S + 60.0 * duration_s + 60.0)
        except subprocess.TimeoutExpired:
            raise UserError(f"body_node did not finish in time (see {blog})") from None
        finally:
            if muscle.poll() is None:
                muscle.send_signal(signal.SIGINT)
            try:
                muscle.wait(timeout=20)
            except subprocess.TimeoutExpired:
                muscle.kill()
                muscle.wait()
    wall = time.monotonic() - t0
    blines = blog.read_text().splitlines()
    if body.returncode != 0:
        last = [ln for ln in blines if "[body_node]" in ln][-1:] or ["(no message)"]
        raise UserError(f"body_node exited with status {body.returncode}: {last[0]} "
                        f"(see {blog})")
    r = replay_hopping(mcap)
    png = out / "hopping_demo.png"
    _plot(r, png)
    done = [ln for ln in blines if "[body_node] done:" in ln]
    print(f"xbridge demo hopping: ran {wall:.1f} s wall "
          f"({done[0].split('done: ')[1] if done else ''})")
    print(f"  recording  {mcap}  (body, muscle and reflex signals, one row per loop step)")
    print(f"  plot       {png}")
    print(f"  logs       {mlog}, {blog}")
    status = "bit-identical" if r["identical"] else (
        "differs: " + ", ".join(f"{k} {v:.3g}" for k, v in r["max_abs_diff"].items() if v))
    print(f"  replay     re-ran {r['n_steps']} loop steps offline: {status}")
    return 0 if r["identical"] else 1


def _plot(r: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    live, off = r["recorded"], r["offline"]
    t = live["time_s"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    lab_live, lab_off = "live (body_node + muscle_node, cosim step)", "offline re-run"
    ax[0].plot(t, live["height_m"], lw=2.5, color="C0", label=lab_live)
    ax[0].plot(t, off["height_m"], lw=1, ls="--", color="k", label=lab_off)
    ax[0].set_ylabel("torso height (m)")
    ax[0].legend(fontsize=8)
    ax[1].plot(t, live["force_N"], lw=2.5, color="C3", label=lab_live)
    ax[1].plot(t, off["force_N"], lw=1, ls="--", color="k", label=lab_off)
    ax[1].set_ylabel("muscle force (N)")
    ax[2].plot(t, live["activation"], lw=2.5, color="C2", label="activation, live")
    ax[2].plot(t, off["activation"], lw=1, ls="--", color="k", label="offline")
    ax[2].plot(t, live["ia_rate_spikes_per_s"] / 500.0, lw=2.5, color="C1",
               label="Ia / 500 spikes/s, live")
    ax[2].plot(t, off["ia_rate_spikes_per_s"] / 500.0, lw=1, ls="--", color="k")
    ax[2].set_ylabel("fraction")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.fill_between(t, 0, 1, where=live["contact"] > 0, color="0.9",
                       transform=a.get_xaxis_transform(), zorder=0)
    fig.suptitle("xbridge demo --scenario hopping: MuJoCo hopper + muscle_node over ROS 2;\n"
                 "live and offline on top of each other (grey: contact)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
