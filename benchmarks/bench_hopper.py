"""Benchmark of the hopper closed loop: real-time factors and the cost of one loop step.

    python benchmarks/bench_hopper.py [--quick] [--no-live]

Offline (in this process, 1 kHz loop, the shipped hopper and muscle, 10 muscle steps of
0.1 ms per loop step): the real-time factor of :func:`xbridge_ros.body.loop.run_offline`
for the cross-bridge and the Hill muscle, and one loop step split into physics (MuJoCo,
``Hopper.step``), muscle (the driver's 10 steps: one ``run_held`` block) and the rest
(reflex, bookkeeping).
Baselines in the same process: the cross-bridge MTU without the spindle, and MuJoCo alone.

Live (two processes, ``muscle_node`` + ``body_node`` on a private DDS domain): the body
node's real-time factor at 1 kHz, its time waiting for the muscle per step, the muscle's
tick work (from its summary line) and the rest of the wait (transport: DDS, executors).
Also the live loop's floor: the same two nodes with a muscle of one cheap model step per
loop step (its model work ~5 us). Targets (issue 16): live >= 1x real time, offline >= 100x.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from xbridge_ros.body.loop import BodyLoop, LoopConfig, run_offline  # noqa: E402
from xbridge_ros.body.muscles import (  # noqa: E402
    crossbridge_driver,
    hill_mtu,
    load_hopper_muscle,
    muscle_file,
    muscle_node_parameters,
    ros_args,
)
from xbridge_ros.core.driver import MuscleDriver  # noqa: E402


def split_offline(muscle: str, duration_s: float) -> dict[str, float]:
    """Per-loop-step costs (us) of physics, muscle and the rest, and the real-time factor."""
    hm = load_hopper_muscle()
    cfg = LoopConfig(duration_s=duration_s)
    drv = crossbridge_driver(hm) if muscle == "crossbridge" else (
        hill_mtu(hm) if muscle == "hill" else MuscleDriver(hm.driver_config().replace(
            spindle=False)))
    loop = BodyLoop(cfg, hm.dt_s)
    with_v = "mtu_velocity_m_per_s" in drv.command_names
    ia_key = "ia_rate_spikes_per_s"
    t_mus = t_phys = 0.0
    pc = time.perf_counter
    h = loop.hopper
    step_phys = h.step

    def timed_step(F, n, _orig=step_phys):
        nonlocal t_phys
        t = pc()
        _orig(F, n)
        t_phys += pc() - t

    h.step = timed_step  # type: ignore[method-assign]
    t0 = pc()
    for _ in range(cfg.n_steps):
        a, L, v = loop.commands()
        cmd = {"activation": a, "mtu_length_m": L}
        if with_v:
            cmd["mtu_velocity_m_per_s"] = v
        t = pc()
        out = drv.run_held(hm.dt_s, loop.muscle_substeps, cmd)
        t_mus += pc() - t
        loop.advance(out["force"], out.get(ia_key, 0.0))
    wall = pc() - t0
    n = cfg.n_steps
    return {"rtf": duration_s / wall, "step_us": wall / n * 1e6, "muscle_us": t_mus / n * 1e6,
            "physics_us": t_phys / n * 1e6, "rest_us": (wall - t_mus - t_phys) / n * 1e6}


def mujoco_alone(n: int = 20000) -> float:
    """MuJoCo step of the hopper alone, us (mj_step + mj_forward per 1 ms loop step)."""
    from xbridge_ros.body.hopper import Hopper

    h = Hopper()
    t = time.perf_counter()
    for _ in range(n):
        h.step(80.0)
    return (time.perf_counter() - t) / n * 1e6


#: A muscle of one cheap model step per loop step (thesis preset at dt 1 ms, the same
#: geometry and spindle): the live loop's floor without the muscle's model work.
FLOOR_MUSCLE = """params:
  preset: thesis
muscle:
  dt_s: 0.001
  n_half_sarcomeres_in_series: 100000.0
  cross_section_area_m2: 0.00255
  spindle_settle_s: 3.0
"""


def body_alone(duration_s: float) -> float:
    """The loop's body side alone (BodyLoop: hopper, reflex, records) with a constant
    muscle force and no muscle, us per loop step: the floor of the offline loop."""
    loop = BodyLoop(LoopConfig(duration_s=duration_s), 1e-4)
    n = loop.config.n_steps
    t = time.perf_counter()
    for _ in range(n):
        loop.commands()
        loop.advance(80.0, 0.0)
    return (time.perf_counter() - t) / n * 1e6


def live(duration_s: float, muscle_path: Path | None = None) -> dict[str, float] | None:
    """Run body_node + muscle_node once (the shipped muscle, or the file muscle_path);
    parse their summary lines."""
    bin_dir = Path(sys.executable).parent
    mn, bn = bin_dir / "muscle_node", bin_dir / "body_node"
    if not (mn.exists() and bn.exists()):
        print("live: muscle_node/body_node not installed (scripts/setup.sh); skipped")
        return None
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    path = muscle_path if muscle_path is not None else muscle_file()
    hm = load_hopper_muscle(path)
    ns = ["--ros-args", "-r", "__ns:=/bench_hop"]
    muscle = subprocess.Popen([str(mn), *ns, *ros_args(muscle_node_parameters(
        hm, 1e-3, path))], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env)
    try:
        body = subprocess.run([str(bn), *ns, "-p", f"duration_s:={float(duration_s)!r}",
                               "-p", f"muscle_file:={path}"],
                              capture_output=True, text=True, env=env, timeout=600)
    finally:
        muscle.send_signal(2)
        _, merr = muscle.communicate(timeout=30)
    m = re.search(r"done: steps=(\d+) sim_s=([\d.]+) wall_s=([\d.]+) real_time_factor=([\d.]+) "
                  r"muscle_wait_s=([\d.]+) physics_s=([\d.]+) outputs_publish_s=([\d.]+)",
                  body.stderr)
    w = re.search(r"tick_work_us_median=([\d.]+)", merr)
    if body.returncode != 0 or m is None:
        print("live run failed:", body.stderr[-500:])
        return None
    n, wall, wait, phys, pub = (int(m[1]), float(m[3]), float(m[5]), float(m[6]),
                                float(m[7]))
    work = float(w[1]) if w else float("nan")
    step = wall / n * 1e6
    wait_us = wait / n * 1e6
    pub_us = pub / n * 1e6
    return {"rtf": float(m[4]), "step_us": step, "wait_us": wait_us, "muscle_tick_us": work,
            "overlapped_publish_us": pub_us, "transport_us": wait_us - work - pub_us,
            "physics_us": phys / n * 1e6, "body_rest_us": step - wait_us - phys / n * 1e6}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--no-live", action="store_true", help="offline only")
    a = ap.parse_args()
    dur = 0.5 if a.quick else 2.0
    run_offline(LoopConfig(duration_s=0.05))  # warm-up (kernel load)
    print(f"offline closed loop, 1 kHz, {dur:g} s simulated, 10 muscle steps of 0.1 ms per "
          f"loop step (medians of one run; a shared 2-core machine)")
    base_mj = mujoco_alone(5000 if a.quick else 20000)
    rows = {}
    for m in ("crossbridge", "crossbridge_no_spindle", "hill"):
        rows[m] = r = split_offline(m, dur)
        print(f"  {m:24s} real-time factor {r['rtf']:7.2f}x  step {r['step_us']:8.1f} us = "
              f"muscle {r['muscle_us']:8.1f} + physics {r['physics_us']:5.1f} + rest "
              f"{r['rest_us']:5.1f} us")
    xb = rows["crossbridge"]
    base_body = body_alone(dur)
    print(f"  floor: the body side alone (BodyLoop, no muscle) {base_body:.1f} us per loop "
          f"step = {1e3 / base_body:.0f}x real time at most")
    print(f"  baseline: MuJoCo alone {base_mj:.1f} us per loop step; the spindle is "
          f"{(xb['muscle_us'] - rows['crossbridge_no_spindle']['muscle_us']) / xb['muscle_us']:.0%}"
          f" of the cross-bridge muscle's cost; offline target 100x: "
          f"{xb['rtf'] / 100:.3f} of it")
    if not a.no_live:
        with tempfile.TemporaryDirectory() as tmp:
            floor_path = Path(tmp) / "floor_muscle.yaml"
            floor_path.write_text(FLOOR_MUSCLE)
            r = live(dur, floor_path)
        if r is not None:
            print(f"live floor (the same loop, a muscle of one thesis step of 1 ms per loop "
                  f"step): real-time factor {r['rtf']:.3f}x; per step {r['step_us']:.0f} us, "
                  f"muscle tick work {r['muscle_tick_us']:.0f} us, transport "
                  f"{r['transport_us']:.0f} us")
        r = live(dur)
        if r is not None:
            print(f"live closed loop (body_node + muscle_node, 1 kHz, {dur:g} s): real-time "
                  f"factor {r['rtf']:.3f}x; per step {r['step_us']:.0f} us = wait for the "
                  f"muscle {r['wait_us']:.0f} us (muscle tick work {r['muscle_tick_us']:.0f} "
                  f"us + the body's publishing of the last step meanwhile "
                  f"{r['overlapped_publish_us']:.0f} us + rest: transport "
                  f"{r['transport_us']:.0f} us) + physics "
                  f"{r['physics_us']:.0f} us + body rest {r['body_rest_us']:.0f} us; "
                  f"target 1x: {r['rtf']:.3f} of it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
