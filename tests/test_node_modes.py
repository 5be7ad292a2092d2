"""muscle_node in its other modes: mtu (tendon), force control, calcium, the spindle.

Real rclpy on a private Context and DDS domain (conftest.py); the node runs in-process
under ``use_sim_time`` and the test publishes ``/clock`` itself, so every tick is known and
the node's outputs can be compared bit for bit with an offline MuscleDriver stepped with the
same commands. Two of the runs are recorded and replayed (``xbridge replay --verify``).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import pytest
from conftest import SimTimeProbe

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.core.driver import DriverConfig, MuscleDriver
from xbridge_ros.core.mtu import TendonParams
from xbridge_ros.core.params import preset
from xbridge_ros.core.spindle import SpindleParams
from xbridge_ros.recording import read_recording
from xbridge_ros.replay import replay_file, verify

MS = 1_000_000  # ns
DT = 0.001
TICK_MS = 5  # steps per /clock advance
AREA = 1e-5
N_HS = 5000
FMAX = 1.62e5 * AREA
SETTLE_S = 0.5

pytestmark = pytest.mark.ros


def start(context, spinner, ns: str, commands, outputs, **params):
    """An in-process sim-time node with params, its probe, anchored; returns (node, probe, t)."""
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode
    overrides = [Parameter("use_sim_time", value=True), Parameter("dt_s", value=DT),
                 Parameter("publish_rate_hz", value=1000.0 / TICK_MS)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    node = MuscleNode(context=context, namespace=ns, parameter_overrides=overrides)
    probe = SimTimeProbe(context, ns, commands, outputs, name="mode_probe",
                         command_settle_s=0.03)
    t = probe.start(spinner, node, 100 * 10**9 + 3, pause_s=0.03)  # anchors (no steps)
    return node, probe, t


def stop(spinner, node, probe) -> tuple[set[str], set[str]]:
    """Close and destroy the node; returns (subscribed, published) topic names."""
    subs = {s.topic_name for s in (*node.subscriptions, *node.polled_subscriptions)} - {
        "/clock", "/parameter_events"}
    pubs = {p.topic_name for p in node.publishers}
    node.close()
    spinner.executor.remove_node(node)
    spinner.executor.remove_node(probe.node)
    node.destroy_node()
    probe.node.destroy_node()
    return subs, pubs


def offline(drv: MuscleDriver, cmds: dict, mode: str, area: float) -> dict:
    """One tick of the offline driver (TICK_MS steps), as the node publishes it."""
    for _ in range(TICK_MS):
        o = drv.step(DT, cmds)
    stress = o["stress_N_per_m2"]
    out = {"force": o["force"] if mode == "mtu" else (stress * area if area > 0 else stress),
           "bound_fraction": o["bound_fraction"], "slack": o["slack"],
           "hs_length": o["hs_length_nm"]}
    if mode == "mtu":
        out.update(fiber_length=o["fiber_length_m"], tendon_length=o["tendon_length_m"])
    if "ia_rate_spikes_per_s" in o:
        out["spindle/ia_rate"] = o["ia_rate_spikes_per_s"]
        out["spindle/ii_rate"] = o["ii_rate_spikes_per_s"]
    return out | {"_raw": o}


def replay_ok(path: Path, capsys, n_outputs: int) -> None:
    capsys.readouterr()
    assert xbridge(["replay", str(path), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "verify: OK, bit-identical" in out, out
    rec, info, result = replay_file(path, verify_outputs=True)
    devs, _ = verify(rec, info, result)
    assert len(devs) == n_outputs and all(d.mismatches == 0 and d.compared >= 5 for d in devs)


def test_mtu_with_spindle_matches_the_driver_balances_forces_and_replays(
        ros_context, spinner, tmp_path, capsys) -> None:
    run = tmp_path / "mtu.mcap"
    cmds_t = ("activation", "mtu_length_cmd", "gamma_dynamic", "gamma_static")
    outs = ("force", "bound_fraction", "slack", "hs_length", "fiber_length", "tendon_length",
            "spindle/ia_rate", "spindle/ii_rate")
    node, probe, t = start(ros_context, spinner, "/mtu", cmds_t, outs, mode="mtu",
                           cross_section_area_m2=AREA, n_half_sarcomeres_in_series=float(N_HS),
                           tendon_model="degroote2016", tendon_slack_length_m=1e-3,
                           spindle_enabled=True, spindle_settle_s=SETTLE_S,
                           record_path=str(run))
    tendon = TendonParams.degroote2016(1e-3, FMAX, 0.049)
    cfg = DriverConfig(mode="mtu", hs_params=preset("thesis"), initial_hs_length_nm=1160.0,
                       tendon=tendon, n_half_sarcomeres_in_series=float(N_HS),
                       cross_section_area_m2=AREA, spindle=True, spindle_params=SpindleParams(),
                       spindle_settle_s=SETTLE_S, backend=node.config.backend)
    assert node.config == cfg  # the parameters describe this muscle
    drv = MuscleDriver(cfg)
    rest = drv.rest_mtu_length_m
    cmds = {"activation": 0.0, "mtu_length_m": rest, "gamma_dynamic": 0.0, "gamma_static": 0.0}
    got, want, mtu = [], [], []

    def run_ticks(n: int, **change) -> None:
        nonlocal t
        if change:
            names = {"activation": "activation", "mtu_length_cmd": "mtu_length_m",
                     "gamma_dynamic": "gamma_dynamic", "gamma_static": "gamma_static"}
            probe.command(**change)
            cmds.update({names[k]: v for k, v in change.items()})
        for _ in range(n):
            t += TICK_MS * MS
            got.append(probe.tick(t))
            want.append(offline(drv, cmds, "mtu", AREA))
            mtu.append(cmds["mtu_length_m"])

    run_ticks(4)
    run_ticks(30, activation=1.0)  # isometric MTU: the fibre shortens, the tendon stretches
    run_ticks(6, activation=0.05, gamma_dynamic=0.5)
    i_rest = len(got)
    run_ticks(1, mtu_length_cmd=rest + 2e-5)
    for k in range(2, 9):  # a stretch ramp of the MTU, 2e-5 m per tick
        run_ticks(1, mtu_length_cmd=rest + 2e-5 * k)
    i_stretch = len(got)
    run_ticks(4, gamma_static=0.3)
    # bad commands: rejected, the node keeps running with the last good values
    for topic, bad in (("mtu_length_cmd", 0.0), ("mtu_length_cmd", math.nan),
                       ("mtu_length_cmd", 5.0), ("activation", 1.5), ("gamma_dynamic", -0.1),
                       ("gamma_static", math.inf)):
        probe.pub[topic].publish(probe._Float64(data=bad))
    time.sleep(0.1)
    run_ticks(3)
    assert node.rejected_commands == 6
    from rclpy.parameter import Parameter
    res = node.set_parameters([Parameter("cross_section_area_m2", value=2e-5)])[0]
    assert not res.successful and "fixed in mode mtu" in res.reason
    subs, pubs = stop(spinner, node, probe)

    for g, w in zip(got, want, strict=True):
        assert g == {k: v for k, v in w.items() if k != "_raw"}  # bit for bit
    for g, w, L in zip(got, want, mtu, strict=True):
        # force balance: the published force is the tendon's at the published tendon length,
        # and the fibre's stress * area equals it to solver tolerance
        assert g["force"] == pytest.approx(tendon.force_N(g["tendon_length"]), rel=1e-9,
                                           abs=1e-12)
        assert abs(w["_raw"]["stress_N_per_m2"] * AREA - g["force"]) <= 1e-6 * FMAX
        assert g["fiber_length"] + g["tendon_length"] == pytest.approx(L, rel=1e-12)
        assert g["fiber_length"] == pytest.approx(N_HS * g["hs_length"] * 1e-9, rel=1e-12)
        for k in ("spindle/ia_rate", "spindle/ii_rate"):
            assert math.isfinite(g[k]) and g[k] >= 0
    iso = got[i_rest - 7]
    assert iso["force"] > 0.5 * FMAX and iso["tendon_length"] > 1e-3  # taut tendon
    assert iso["hs_length"] < 1160.0  # the fibre shortened against the tendon
    ia = [g["spindle/ia_rate"] for g in got]
    assert max(ia[i_rest:i_stretch]) > 1.2 * ia[i_rest - 1]  # Ia rises during the stretch
    assert got[i_stretch - 1]["hs_length"] > got[i_rest - 1]["hs_length"] + 1.0
    # only the mode's topics exist (per-muscle commands, and their array forms)
    ns = "/mtu/"
    assert subs == {ns + k for k in cmds_t} | {ns + "activations", ns + "mtu_length_cmds",
                                               ns + "muscle_commands"}
    assert {ns + k for k in outs} <= pubs
    assert not pubs & {ns + k for k in ("length_cmd", "force_cmd", "calcium", "activation")}
    # record -> replay, bit-identical, every output including the spindle's
    rec = read_recording(run)
    meta = rec.metadata["xbridge"]
    assert meta["mode"] == "mtu" and meta["spindle_enabled"] == "true"
    assert set(rec.types) >= {ns + k for k in cmds_t + outs}
    replay_ok(run, capsys, len(outs))
    csv_path = tmp_path / "mtu.csv"
    assert xbridge(["replay", str(run), "-o", str(csv_path)]) == 0
    with open(csv_path) as fp:
        rows = list(csv.DictReader(fp))
    assert [float(r["tendon_length_m"]) for r in rows] == [g["tendon_length"] for g in got]
    assert [float(r["ia_rate_spikes_per_s"]) for r in rows] == ia
    assert [float(r["mtu_length_m"]) for r in rows] == mtu


def test_force_mode_with_calcium_shortens_under_load_and_replays(
        ros_context, spinner, tmp_path, capsys) -> None:
    run = tmp_path / "force.mcap"
    cmds_t = ("calcium", "force_cmd")
    outs = ("force", "bound_fraction", "slack", "hs_length")
    node, probe, t = start(ros_context, spinner, "/iso", cmds_t, outs, mode="force",
                           activation_input="calcium", record_path=str(run))
    cfg = DriverConfig(mode="force", activation="calcium", hs_params=preset("thesis"),
                       initial_hs_length_nm=1160.0, cross_section_area_m2=1.0,
                       backend=node.config.backend)
    assert node.config == cfg  # area 0: force and force_cmd in N m^-2
    drv = MuscleDriver(cfg)
    cmds = {"calcium_M": 0.0, "force_cmd": 0.0}
    got, want = [], []
    load = 0.4 * 1.62e5  # N m^-2, below the isometric stress

    def run_ticks(n: int, **change) -> None:
        nonlocal t
        if change:
            probe.command(**change)
            cmds.update({"calcium_M" if k == "calcium" else k: v for k, v in change.items()})
        for _ in range(n):
            t += TICK_MS * MS
            got.append(probe.tick(t))
            want.append(offline(drv, cmds, "force", 0.0))

    run_ticks(3)
    run_ticks(40, calcium=1e-4, force_cmd=load)
    i_load = len(got)
    run_ticks(8)
    i_release = len(got)
    run_ticks(3, force_cmd=0.0)  # release to zero load
    for topic, bad in (("force_cmd", -1.0), ("force_cmd", math.nan), ("calcium", -1e-6),
                       ("calcium", math.inf), ("calcium", 2.0)):
        probe.pub[topic].publish(probe._Float64(data=bad))
    time.sleep(0.1)
    run_ticks(2)
    assert node.rejected_commands == 5
    subs, pubs = stop(spinner, node, probe)

    for g, w in zip(got, want, strict=True):
        assert g == {k: v for k, v in w.items() if k != "_raw"}
    # the load is met and, below isometric, the fibre shortens (isotonic)
    L = [g["hs_length"] for g in got]
    for g in got[i_load:i_release]:
        assert g["force"] == pytest.approx(load, rel=1e-6)
    assert all(b < a for a, b in zip(L[i_load:i_release], L[i_load + 1:i_release]))
    v_load = (L[i_release - 1] - L[i_load]) / ((i_release - 1 - i_load) * TICK_MS * DT)
    v_free = (L[i_release + 1] - L[i_release]) / (TICK_MS * DT)
    assert v_load < 0 and v_free < v_load  # faster shortening at zero load
    assert subs == {"/iso/calcium", "/iso/force_cmd", "/iso/force_cmds", "/iso/muscle_commands"}
    assert not pubs & {"/iso/fiber_length", "/iso/spindle/ia_rate", "/iso/tendon_length"}
    replay_ok(run, capsys, len(outs))


def test_length_mode_calcium_and_spindle_matches_the_driver(ros_context, spinner, tmp_path,
                                                            capsys) -> None:
    cmds_t = ("calcium", "length_cmd", "gamma_dynamic", "gamma_static")
    outs = ("force", "bound_fraction", "slack", "hs_length", "spindle/ia_rate",
            "spindle/ii_rate")
    node, probe, t = start(ros_context, spinner, "/ca", cmds_t, outs,
                           activation_input="calcium", spindle_enabled=True,
                           spindle_settle_s=SETTLE_S, cross_section_area_m2=AREA,
                           record_path=str(tmp_path / "mid.mcap"))
    drv = MuscleDriver(node.config)
    assert node.config.mode == "length" and node.config.activation == "calcium"
    cmds = {"calcium_M": 0.0, "length_cmd_nm": 1160.0, "gamma_dynamic": 0.0,
            "gamma_static": 0.0}
    got, want = [], []

    def run_ticks(n: int, **change) -> None:
        nonlocal t
        names = {"calcium": "calcium_M", "length_cmd": "length_cmd_nm"}
        if change:
            probe.command(**change)
            cmds.update({names.get(k, k): v for k, v in change.items()})
        for _ in range(n):
            t += TICK_MS * MS
            got.append(probe.tick(t))
            want.append(offline(drv, cmds, "length", AREA))

    run_ticks(2)
    run_ticks(60, calcium=1e-4)  # a calcium step
    probe.call_record(False)
    run_ticks(3)
    assert probe.call_record(True) == f"recording to {tmp_path / 'mid_1.mcap'}"  # mid-run
    i_stretch = len(got)
    for k in range(1, 6):
        run_ticks(1, length_cmd=1160.0 + 2.0 * k)
    probe.pub["length_cmd"].publish(probe._Float64(data=1e6))  # rejected
    time.sleep(0.05)
    run_ticks(2)
    assert node.rejected_commands == 1
    stop(spinner, node, probe)
    for name in ("mid.mcap", "mid_1.mcap"):  # from start-up, and started mid-run
        replay_ok(tmp_path / name, capsys, len(outs))
    for g, w in zip(got, want, strict=True):
        assert g == {k: v for k, v in w.items() if k != "_raw"}
    # calcium step: force rises, then is steady
    F = [g["force"] for g in got[:i_stretch - 3]]
    assert F[1] == 0.0 and F[10] > F[5] > F[2] > 0
    assert abs(F[-1] - F[-2]) < 1e-3 * F[-1] and F[-1] > 0.7 * FMAX
    ia = [g["spindle/ia_rate"] for g in got]
    assert all(math.isfinite(x) and x >= 0 for x in ia)
    assert max(ia[i_stretch:]) > 1.2 * ia[i_stretch - 1]


def test_mode_parameters_are_checked_and_mapped(ros_context, tmp_path) -> None:
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode, NodeStartupError

    def make(**params):
        return MuscleNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])

    for params, reason in (
            ({"mode": "velocity"}, "mode='velocity' must be one of length, mtu, force"),
            ({"activation_input": "voltage"}, "activation_input='voltage'"),
            ({"mode": "mtu"}, "mode mtu needs cross_section_area_m2 > 0"),
            ({"mode": "mtu", "cross_section_area_m2": 1e-5, "tendon_model": "steel"},
             "tendon_model='steel'"),
            ({"mode": "mtu", "cross_section_area_m2": 1e-5, "mtu_length_cmd_max_m": 1e-9},
             "outside the accepted range"),  # the rest MTU length is not accepted
            ({"spindle_enabled": True, "spindle_params_file": str(tmp_path / "nope.yaml")},
             "spindle_params_file")):
        with pytest.raises(NodeStartupError, match=reason):
            make(**params)
    # the spindle gains and a spindle parameter file reach the driver
    node = make(spindle_enabled=True, spindle_settle_s=0.0,
                spindle_k_yank_bag_spikes_per_s_per_N_per_m2_per_s=2e-4)
    assert node.config.spindle_params == SpindleParams(
        k_yank_bag_spikes_per_s_per_N_per_m2_per_s=2e-4)
    assert node.describe_parameter("spindle_ia_threshold_spikes_per_s").read_only
    node.destroy_node()
    f = tmp_path / "spindle.yaml"
    f.write_text("ia_threshold_spikes_per_s: 7.5\nlength_gain: 0.8\n")
    node = make(spindle_enabled=True, spindle_settle_s=0.0, spindle_params_file=str(f))
    assert node.config.spindle_params == SpindleParams(ia_threshold_spikes_per_s=7.5,
                                                       length_gain=0.8)
    node.destroy_node()
    # a linear tendon: stiffness given, or derived from the force at a strain
    node = make(mode="mtu", cross_section_area_m2=1e-5, tendon_model="linear",
                tendon_stiffness_N_per_m=3e4, n_half_sarcomeres_in_series=100.0)
    assert node.config.tendon == TendonParams.linear(1e-3, 3e4)
    assert node.config.n_half_sarcomeres_in_series == 100.0 and node.driver is not None
    node.destroy_node()
    node = make(mode="mtu", cross_section_area_m2=1e-5, tendon_model="none")
    assert node.config.tendon is None
    node.destroy_node()
    node = make()  # the plain length mode steps the half-sarcomere directly
    assert node.driver is None and node.config == DriverConfig(
        hs_params=preset("thesis"), initial_hs_length_nm=1160.0,
        backend=node.config.backend)
    node.destroy_node()


def test_config_file_lists_every_parameter_with_its_default(ros_context) -> None:
    import yaml

    from xbridge_ros.ros.muscle_node import PARAMETERS, MuscleNode
    path = Path(__file__).resolve().parents[1] / "config" / "muscle.yaml"
    values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    assert set(values) == set(PARAMETERS) | {"use_sim_time"}
    for name, spec in PARAMETERS.items():
        default = spec.default
        assert values[name] == default and type(values[name]) is type(default), name
    node = MuscleNode(context=ros_context, cli_args=["--ros-args", "--params-file", str(path)])
    assert node.mode == ("length", "direct", False)
    node.destroy_node()
