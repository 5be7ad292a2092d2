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
import math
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
    ros_args,
)
from xbridge_ros.core.driver import MuscleDriver  # noqa: E402
from xbridge_ros.ros.body_node import muscle_node_parameters_for  # noqa: E402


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


def _env() -> dict[str, str]:
    """The environment of the benchmark's nodes: a domain of its own, localhost discovery
    (this process's own nodes use the same: set in main())."""
    return dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _bins() -> tuple[Path, Path] | None:
    bin_dir = Path(sys.executable).parent
    mn, bn = bin_dir / "muscle_node", bin_dir / "body_node"
    if not (mn.exists() and bn.exists()):
        print("live: muscle_node/body_node not installed (scripts/setup.sh); skipped")
        return None
    return mn, bn


def live(duration_s: float, muscle_path: Path | None = None,
         coupling: str = "clock") -> dict[str, float] | None:
    """Run body_node + muscle_node once (the shipped muscle, or the file muscle_path) with
    the given coupling (clock: the /clock lockstep; cosim: the co-simulation step); parse
    their summary lines."""
    bins = _bins()
    if bins is None:
        return None
    mn, bn = bins
    env = _env()
    path = muscle_path if muscle_path is not None else muscle_file()
    hm = load_hopper_muscle(path)
    ns = ["--ros-args", "-r", "__ns:=/bench_hop"]
    muscle = subprocess.Popen([str(mn), *ns, *ros_args(muscle_node_parameters_for(
        coupling, hm, 1e-3, path))], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env)
    try:
        body = subprocess.run([str(bn), *ns, "-p", f"duration_s:={float(duration_s)!r}",
                               "-p", f"muscle_file:={path}", "-p", f"coupling:={coupling}"],
                              capture_output=True, text=True, env=env, timeout=600)
    finally:
        muscle.send_signal(2)
        _, merr = muscle.communicate(timeout=30)
    m = re.search(r"done: steps=(\d+) sim_s=([\d.]+) wall_s=([\d.]+) real_time_factor=([\d.]+) "
                  r"muscle_wait_s=([\d.]+) physics_s=([\d.]+) outputs_publish_s=([\d.]+)",
                  body.stderr)
    w = re.search(r"step_work_us_median=([\d.]+)" if coupling == "cosim"
                  else r"tick_work_us_median=([\d.]+)", merr)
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


def muscle_set_parameters(n: int) -> dict:
    """muscle_node parameters of n hopper muscles (mtu, spindle) in one cosim node."""
    p = muscle_node_parameters_for("cosim", load_hopper_muscle(), 1e-3, muscle_file())
    p["muscles"] = [f"m{i}" for i in range(n)]
    return p


def _commands(n: int, k: int, L0: float) -> dict[str, float]:
    """Step k's commands of n muscles: activation and MTU length as slow sines."""
    x = math.sin(2 * math.pi * 2.0 * k * 1e-3)
    cmd = {}
    for i in range(n):
        cmd[f"m{i}/activation"] = 0.3 + 0.2 * x
        cmd[f"m{i}/mtu_length_cmd"] = L0 * (1 + 0.01 * math.sin(2 * math.pi * 3.0 * k * 1e-3
                                                                 + i))
    return cmd


def live_set(n: int, duration_s: float) -> dict[str, float] | None:
    """A simulator (this process: an rclpy node and CosimClient, no body) driving one
    muscle_node of n hopper muscles on the co-simulation step at 1 kHz: the real-time
    factor and the muscle node's median work per step."""
    bins = _bins()
    if bins is None:
        return None
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from xbridge_ros.ros.cosim import CosimClient

    env = _env()
    ns = f"/bench_set{n}"
    muscle = subprocess.Popen([str(bins[0]), "--ros-args", "-r", f"__ns:={ns}",
                               *ros_args(muscle_set_parameters(n))],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    ex = EventsExecutor(context=ctx)
    node = Node("bench_sim", namespace=ns, context=ctx)
    client = CosimClient(node)  # its entities before the node is spun (EventsExecutor)
    ex.add_node(node)
    import threading

    stop = threading.Event()

    def spin() -> None:  # spin_once in a loop (EventsExecutor.spin() on a thread of its
        while not stop.is_set():  # own did not deliver the replies here)
            ex.spin_once(timeout_sec=0.1)

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    try:
        if not client.wait_for_server(120.0):
            print(f"live set {n}: no muscle node")
            return None
        L0 = load_hopper_muscle().rest_mtu_length_m
        client.start(0, 600.0)
        steps = int(round(duration_s * 1e3))
        cmds = [_commands(n, k, L0) for k in range(steps)]
        client.step(1_000_000, cmds[0], 120.0)  # the first (kernel loading) untimed
        t0 = time.perf_counter()
        for k in range(1, steps):
            client.step((k + 1) * 1_000_000, cmds[k], 60.0)
        wall = time.perf_counter() - t0
    finally:
        stop.set()
        th.join(timeout=5.0)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
        muscle.send_signal(2)
        _, merr = muscle.communicate(timeout=60)
    w = re.search(r"step_work_us_median=([\d.]+)", merr)
    sim = (steps - 1) * 1e-3
    return {"rtf": sim / wall, "step_us": wall / (steps - 1) * 1e6,
            "muscle_work_us": float(w[1]) if w else float("nan")}


def node_overhead(n: int, reps: int = 2000) -> dict[str, float]:
    """The muscle node's work per co-simulation step in this process (no transport): the
    request handler fed CDR requests directly, split into its parts (medians, us), against
    the model alone (the muscles' ``MuscleDriver.run_held``, as the offline loop runs it)."""
    import statistics

    import rclpy
    from rclpy.parameter import Parameter

    from xbridge_ros.recording.cdr import JointStateEncoder
    from xbridge_ros.ros.muscle_node import MuscleNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(_env()["ROS_DOMAIN_ID"]))
    p = muscle_set_parameters(n) if n > 1 else muscle_node_parameters_for(
        "cosim", load_hopper_muscle(), 1e-3, muscle_file())
    node = MuscleNode(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in p.items()])
    try:
        svc, pc = node.cosim, time.perf_counter
        svc._on_request(JointStateEncoder([], (0, 0, 0)).encode(0))
        L0 = load_hopper_muscle().rest_mtu_length_m
        cmd = _commands(n, 0, L0) if n > 1 else {"activation": 0.3, "mtu_length_cmd": L0}
        enc = JointStateEncoder(list(cmd), (len(cmd), 0, 0))
        vals = list(cmd.values())
        parts: dict[str, list[float]] = {k: [] for k in (
            "decode", "decide", "hold", "tick", "encode", "publish", "total", "model")}
        session, layout, node_lock = svc.session, svc.layout, node.lock
        drivers = [m.driver for m in node.loop.muscles]
        snaps = [m.commands.snapshot() for m in node.loop.muscles]
        dt = node.loop.dt_s
        for k in range(reps + 200):
            data = enc.encode((k + 1) * 1_000_000, vals)
            t0 = pc()
            req = svc._decoder.decode(data)
            t1 = pc()
            with node_lock:
                d = session.decide(req.stamp_ns, req.name, req.position)
                t2 = pc()
                svc.hold(d)
                t3 = pc()
                res = node.run_tick(lambda d=d: d.t_ns, take=False)
                t4 = pc()
                b = layout.encode(d.t_ns, res.values)
                t5 = pc()
                svc._pub.publish(b)
                t6 = pc()
            # the model alone: the same drivers' run_held again (their state moves on;
            # the work per call is the same)
            t7 = pc()
            for drv, c in zip(drivers, snaps):
                drv.run_held(dt, 10, c)
            t8 = pc()
            if k >= 200:
                for key, a, b_ in (("decode", t0, t1), ("decide", t1, t2), ("hold", t2, t3),
                                   ("tick", t3, t4), ("encode", t4, t5), ("publish", t5, t6),
                                   ("total", t0, t6), ("model", t7, t8)):
                    parts[key].append((b_ - a) * 1e6)
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    out = {k: statistics.median(v) for k, v in parts.items()}
    out["node"] = out["total"] - out["model"]
    return out


class _Nothing:
    def __enter__(self) -> _Nothing:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


class Busy:
    """One busy process beside the run (a Python loop), for the loaded figures."""

    def __enter__(self) -> Busy:
        self.p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        return self

    def __exit__(self, *exc: object) -> None:
        self.p.kill()
        self.p.wait()


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--no-live", action="store_true", help="offline only")
    ap.add_argument("--muscles", type=lambda t: [int(x) for x in t.split(",") if x],
                    default=[1, 10, 100], help="live muscle-set sizes (default 1,10,100)")
    ap.add_argument("--skip-floor", action="store_true", help="no live floor run")
    a = ap.parse_args()
    os.environ.update(_env())  # this process's rclpy nodes on the same domain and range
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
    if a.no_live:
        return 0
    print(f"muscle_node's work per co-simulation step, in-process (no transport; medians "
          f"of 2000; {load()}):")
    for n in (1, 10):
        o = node_overhead(n)
        print(f"  {n:3d} muscle(s): {o['total']:7.1f} us = model {o['model']:7.1f} us "
              f"(run_held of each muscle) + node {o['node']:6.1f} us (decode {o['decode']:.1f}"
              f", decide {o['decide']:.1f}, hold {o['hold']:.1f}, tick without the model "
              f"{o['tick'] - o['model']:.1f}, encode {o['encode']:.1f}, publish "
              f"{o['publish']:.1f})")
    for label, ctx in (("idle (nothing of ours beside)", _Nothing), ("loaded (one busy "
                                                                      "process beside)", Busy)):
        with ctx():
            print(f"live hopper, {label}, {dur:g} s, {load()}:")
            if not a.skip_floor:
                with tempfile.TemporaryDirectory() as tmp:
                    floor_path = Path(tmp) / "floor_muscle.yaml"
                    floor_path.write_text(FLOOR_MUSCLE)
                    r = live(dur, floor_path, "cosim")
                if r is not None:
                    print(f"  floor, cosim (a muscle of one thesis step of 1 ms per loop "
                          f"step): real-time factor {r['rtf']:.3f}x; per step "
                          f"{r['step_us']:.0f} us")
            for coupling in ("clock", "cosim"):
                r = live(dur, coupling=coupling)
                if r is not None:
                    print(f"  {coupling:5s}: real-time factor {r['rtf']:.3f}x; per step "
                          f"{r['step_us']:.0f} us = wait for the muscle {r['wait_us']:.0f} us "
                          f"(muscle work {r['muscle_tick_us']:.0f} us median + body's "
                          f"publishing meanwhile {r['overlapped_publish_us']:.0f} + transport "
                          f"and the rest {r['transport_us']:.0f}) + physics "
                          f"{r['physics_us']:.0f} + body rest {r['body_rest_us']:.0f} us")
            for n in a.muscles:
                r = live_set(n, dur)
                if r is not None:
                    print(f"  cosim, {n:3d} muscles, no body (a simulator loop in the "
                          f"benchmark process): real-time factor {r['rtf']:.3f}x; per step "
                          f"{r['step_us']:.0f} us, muscle node work {r['muscle_work_us']:.0f} "
                          f"us median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
