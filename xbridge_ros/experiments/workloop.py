"""Work loops (ROS-free): sinusoidal MTU length, phased stimulation, net work per cycle.

Units: lengths m (MTU, fibre, tendon) or nm (half-sarcomere), force N, work J,
power W, time s, frequency Hz, phases and duty cycles as fractions of a cycle.

Protocol. The MTU length is

    L(t) = L_mean + A cos(2 pi f t)

so every cycle starts at the longest length (cycle phase 0) and the muscle
shortens during the first half-cycle and is lengthened during the second. The
stimulus is on while the cycle phase lies within ``duty_cycle`` after
``stim_phase`` (both fractions of a cycle, wrapping): ``stim_phase = 0`` starts
the burst at the longest length, i.e. at the onset of shortening.

Sign convention. The work done BY the muscle ON the environment is positive
when it shortens under load: W = -integral F dL. Over one closed cycle
W_net = -(loop integral of F dL) equals the area enclosed by the force-length
loop when it runs counter-clockwise (length on x, force on y): a
counter-clockwise loop is net positive work (a motor), a clockwise loop net
negative work (a brake). Mean power = W_net * f. The tendon is elastic, so in a
periodic steady state the MTU's net work equals the fibre's (``fiber_net_work_J``).

Also here: :func:`run_workloop_sweep` (CSV, JSON and PNG of a phase sweep),
:func:`workloop_protocol` (the same experiment in the protocol language of
:mod:`xbridge_ros.core.protocols`, for protocol_player; a sinusoid is not a
length mode there, so it is written as piecewise-linear ``ramp_to_nm``
segments) and :func:`make_docs_figures` (the figures of ``docs/extensions.md``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.activation import CalciumActivation
from ..core.mtu import ISOMETRIC_STRESS_N_PER_M2, MuscleTendonUnit, TendonParams

__all__ = [
    "WorkLoopSpec", "default_mtu", "make_docs_figures", "net_work_J", "path_work_J",
    "run_workloop",
    "run_workloop_sweep", "stimulus_on", "workloop_mtu_protocol", "workloop_protocol",
    "write_workloop_mtu_protocol", "write_workloop_protocol",
]

#: Default MTU of the work-loop experiment: 5000 half-sarcomeres (5.8 mm fibre at L0),
#: 1e-5 m^2 (F_max about 1.62 N), De Groote tendon of 1 mm slack length.
DEFAULT_N_HS = 5000
DEFAULT_AREA_M2 = 1e-5
DEFAULT_TENDON_SLACK_M = 1e-3


@dataclass(frozen=True)
class WorkLoopSpec:
    """One work-loop experiment (units in every name).

    Attributes:
        frequency_hz: cycle frequency, Hz.
        amplitude_m: half the peak-to-peak MTU length excursion, m.
        stim_phase: stimulus onset, fraction of a cycle after the longest length.
        duty_cycle: stimulus duration, fraction of a cycle (0..1).
        f_act_on: activation during the stimulus (direct activation), 0..1.
        n_cycles: cycles to run; work is reported for every cycle, the last is
            the (near) steady one.
        dt_s: time step, s.
        mean_length_m: mean MTU length, m; None: the MTU's rest length
            (fibre at L0, tendon at slack).
        activation: ``"direct"`` (f_act switches between 0 and f_act_on) or
            ``"calcium"`` (calcium switches between 0 and calcium_on_M and
            f_act follows :class:`CalciumActivation`).
        calcium_on_M: calcium during the stimulus, mol/L (calcium activation).
    """

    frequency_hz: float = 1.0
    amplitude_m: float = 5e-5
    stim_phase: float = 0.0
    duty_cycle: float = 0.3
    f_act_on: float = 1.0
    n_cycles: int = 3
    dt_s: float = 1e-3
    mean_length_m: float | None = None
    activation: str = "direct"
    calcium_on_M: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("frequency_hz", "dt_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be a finite number > 0")
        if not (math.isfinite(self.amplitude_m) and self.amplitude_m >= 0):
            raise ValueError(f"amplitude_m={self.amplitude_m!r} must be >= 0 m")
        if not 0.0 <= self.duty_cycle <= 1.0:
            raise ValueError(f"duty_cycle={self.duty_cycle!r} must be in [0, 1]")
        if not 0.0 <= self.f_act_on <= 1.0:
            raise ValueError(f"f_act_on={self.f_act_on!r} must be in [0, 1]")
        if not math.isfinite(self.stim_phase):
            raise ValueError(f"stim_phase={self.stim_phase!r} must be finite")
        if int(self.n_cycles) != self.n_cycles or self.n_cycles < 1:
            raise ValueError(f"n_cycles={self.n_cycles!r} must be an integer >= 1")
        if self.activation not in ("direct", "calcium"):
            raise ValueError(f"activation={self.activation!r} must be 'direct' or 'calcium'")
        spc = 1.0 / (self.frequency_hz * self.dt_s)
        if abs(spc - round(spc)) > 1e-6 * spc:
            raise ValueError(
                f"1 / (frequency_hz * dt_s) = {spc!r} must be a whole number of steps")

    @property
    def steps_per_cycle(self) -> int:
        """Time steps in one cycle."""
        return int(round(1.0 / (self.frequency_hz * self.dt_s)))

    def replace(self, **changes: Any) -> WorkLoopSpec:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def stimulus_on(cycle_phase: float | np.ndarray, stim_phase: float,
                duty_cycle: float) -> np.ndarray:
    """True where the cycle phase (fraction) lies within duty_cycle after stim_phase."""
    u = np.mod(np.asarray(cycle_phase, dtype=float) - stim_phase, 1.0)
    return u < duty_cycle - 1e-12


def net_work_J(length_m: np.ndarray, force_N: np.ndarray) -> float:
    """Net work BY the muscle over a closed loop, J: -loop integral of F dL (trapezoid).

    The samples run once round the loop; if the last sample differs from the
    first, the loop is closed by joining them. Counter-clockwise in (length,
    force) is positive.
    """
    L = np.asarray(length_m, dtype=float)
    F = np.asarray(force_N, dtype=float)
    if L.shape != F.shape or L.ndim != 1 or L.size < 2:
        raise ValueError("length_m and force_N must be 1-D arrays of the same length >= 2")
    if L[0] != L[-1] or F[0] != F[-1]:
        L = np.append(L, L[0])
        F = np.append(F, F[0])
    return float(-np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(L)))


def path_work_J(length_m: np.ndarray, force_N: np.ndarray) -> float:
    """Work BY the muscle along an open path, J: -integral of F dL (trapezoid, not closed).

    Over a path that returns to its starting length this equals :func:`net_work_J`.
    """
    L = np.asarray(length_m, dtype=float)
    F = np.asarray(force_N, dtype=float)
    if L.shape != F.shape or L.ndim != 1 or L.size < 2:
        raise ValueError("length_m and force_N must be 1-D arrays of the same length >= 2")
    return float(-np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(L)))


def default_mtu(tendon: str | TendonParams | None = "degroote2016",
                hs_params: Any = "thesis", n_hs: float = DEFAULT_N_HS,
                area_m2: float = DEFAULT_AREA_M2,
                tendon_slack_m: float = DEFAULT_TENDON_SLACK_M,
                backend: str = "auto") -> MuscleTendonUnit:
    """The work-loop MTU: ``tendon`` ``"degroote2016"``, ``"linear"``, a TendonParams or None."""
    fmax = ISOMETRIC_STRESS_N_PER_M2 * area_m2
    if isinstance(tendon, str):
        t = TendonParams(kind=tendon, slack_length_m=tendon_slack_m, max_isometric_force_N=fmax)
    else:
        t = tendon
    return MuscleTendonUnit(hs_params, t, n_hs, area_m2, backend=backend)


def run_workloop(spec: WorkLoopSpec = WorkLoopSpec(),
                 mtu: MuscleTendonUnit | None = None) -> dict[str, Any]:
    """Run a work loop from rest; returns traces and the work of every cycle.

    Args:
        spec: the experiment.
        mtu: the muscle-tendon unit (reset here; default :func:`default_mtu`).

    Returns:
        dict of arrays over steps (``t_s``, ``mtu_length_m``, ``force_N``,
        ``fiber_length_m``, ``tendon_length_m``, ``hs_length_nm``, ``f_act``,
        ``stimulus``, ``residual_N``) of length T + 1 (sample 0 is one passive step
        at the starting length, t = 0; sample j the state after step j), and ``work_per_cycle_J`` /
        ``fiber_work_per_cycle_J`` (per cycle, J: -integral F dL of the MTU and of the
        fibre over the cycle, :func:`path_work_J`), ``net_work_J`` and
        ``fiber_net_work_J`` (last cycle, J), ``mean_power_W`` (last cycle, W),
        ``peak_force_N``, ``n_trials_mean``.
    """
    m = mtu if mtu is not None else default_mtu()
    m.reset()
    Lmean = m.rest_mtu_length_m if spec.mean_length_m is None else spec.mean_length_m
    n = spec.steps_per_cycle
    T = n * int(spec.n_cycles)
    k = np.arange(T + 1)
    t = k * spec.dt_s
    phase = np.mod(k / n, 1.0)
    L = Lmean + spec.amplitude_m * np.cos(2.0 * np.pi * phase)
    stim = stimulus_on(phase, spec.stim_phase, spec.duty_cycle)
    act = CalciumActivation() if spec.activation == "calcium" else None
    keys = ("force_N", "fiber_length_m", "tendon_length_m", "hs_length_nm", "f_act",
            "residual_N")
    out = {key: np.empty(T + 1) for key in keys}
    trials = 0
    for j in range(T + 1):
        if j > 0:
            # step j runs from t[j-1] to t[j] with the stimulus of its start
            on = bool(stim[j - 1])
            if act is not None:
                fa = act.step(spec.dt_s, spec.calcium_on_M if on else 0.0).f_act
            else:
                fa = spec.f_act_on if on else 0.0
        else:
            fa = 0.0  # sample 0: one passive step at L[0] that sets the fibre/tendon split
        r = m.step(spec.dt_s, fa, float(L[j]))
        trials += r.n_trials
        out["force_N"][j] = r.force_N
        out["fiber_length_m"][j] = r.fiber_length_m
        out["tendon_length_m"][j] = r.tendon_length_m
        out["hs_length_nm"][j] = r.hs_length_nm
        out["f_act"][j] = r.f_act
        out["residual_N"][j] = r.residual_N
    # open-path integrals over each cycle: the MTU path is closed (it returns to its
    # length), the fibre's only in a periodic steady state; closing the fibre's path
    # artificially would add work that was never done
    W = np.array([path_work_J(L[c * n:(c + 1) * n + 1], out["force_N"][c * n:(c + 1) * n + 1])
                  for c in range(int(spec.n_cycles))])
    Wf = np.array([path_work_J(out["fiber_length_m"][c * n:(c + 1) * n + 1],
                               out["force_N"][c * n:(c + 1) * n + 1])
                   for c in range(int(spec.n_cycles))])
    return {"t_s": t, "mtu_length_m": L, "stimulus": stim, **out,
            "work_per_cycle_J": W, "fiber_work_per_cycle_J": Wf, "net_work_J": float(W[-1]),
            "fiber_net_work_J": float(Wf[-1]), "mean_power_W": float(W[-1] * spec.frequency_hz),
            "peak_force_N": float(out["force_N"].max()), "n_trials_mean": trials / (T + 1),
            "steps_per_cycle": n, "mean_length_m": Lmean}


def run_workloop_sweep(out_dir: str | Path, phases: Sequence[float] | None = None,
                       quick: bool = False, spec: WorkLoopSpec | None = None,
                       mtu_factory: Callable[[], MuscleTendonUnit] | None = None,
                       stem: str = "workloop") -> dict[str, Any]:
    """Sweep the stimulus phase; write ``STEM.csv``, ``STEM.json``, ``STEM.png``.

    Args:
        out_dir: directory for the files (created).
        phases: stimulus phases (fractions of a cycle); default 12 from 0 to 11/12
            (quick: 4 from 0 to 0.75).
        quick: fewer phases and 2 cycles at 2 ms steps (tests).
        spec: the base experiment (default :class:`WorkLoopSpec`); its stim_phase
            is replaced by each phase.
        mtu_factory: builds the MTU (default :func:`default_mtu`).
        stem: file name stem (default ``"workloop"``).

    Returns:
        dict with ``phases``, ``net_work_J``, ``fiber_net_work_J``, ``mean_power_W``,
        ``peak_force_N`` (arrays over phases), ``runs`` (the loop traces) and
        ``files`` (paths written).
    """
    base = spec if spec is not None else WorkLoopSpec()
    if quick:
        base = base.replace(n_cycles=2, dt_s=2e-3)
        if phases is None:
            phases = (0.0, 0.25, 0.5, 0.75)
    if phases is None:
        phases = tuple(i / 12 for i in range(12))
    factory = mtu_factory if mtu_factory is not None else default_mtu
    runs = []
    for ph in phases:
        runs.append(run_workloop(base.replace(stim_phase=float(ph)), factory()))
    res = {"phases": np.asarray(phases, dtype=float),
           "net_work_J": np.array([r["net_work_J"] for r in runs]),
           "fiber_net_work_J": np.array([r["fiber_net_work_J"] for r in runs]),
           "mean_power_W": np.array([r["mean_power_W"] for r in runs]),
           "peak_force_N": np.array([r["peak_force_N"] for r in runs]), "runs": runs}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path, png_path = (out / f"{stem}.csv", out / f"{stem}.json",
                                     out / f"{stem}.png")
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["stim_phase", "net_work_J", "fiber_net_work_J", "mean_power_W",
                    "peak_force_N"])
        for i, ph in enumerate(res["phases"]):
            w.writerow([f"{ph:.6g}", f"{res['net_work_J'][i]:.9g}",
                        f"{res['fiber_net_work_J'][i]:.9g}", f"{res['mean_power_W'][i]:.9g}",
                        f"{res['peak_force_N'][i]:.9g}"])
    summary = {
        "spec": dataclasses.asdict(base), "quick": quick,
        "sign_convention": "work done BY the muscle on the environment is positive "
                           "(W = -loop integral F dL; counter-clockwise force-length loop > 0)",
        "length": "L(t) = L_mean + amplitude_m cos(2 pi f t); phase 0 = longest length",
        "phases": res["phases"].tolist(), "net_work_J": res["net_work_J"].tolist(),
        "fiber_net_work_J": res["fiber_net_work_J"].tolist(),
        "mean_power_W": res["mean_power_W"].tolist(),
        "peak_force_N": res["peak_force_N"].tolist(),
        "best_phase": float(res["phases"][int(np.argmax(res["net_work_J"]))]),
        "max_net_work_J": float(res["net_work_J"].max()),
        "min_net_work_J": float(res["net_work_J"].min()),
    }
    json_path.write_text(json.dumps(summary, indent=2))
    _plot_workloop(res, base, png_path)
    res["files"] = [str(csv_path), str(json_path), str(png_path)]
    return res


# ------------------------------------------------------------------- protocol
def workloop_protocol(length_nm: float = 1160.0, amplitude_nm: float = 10.0,
                      frequency_hz: float = 1.0, stim_phase: float = 0.0,
                      duty_cycle: float = 0.3, f_act_on: float = 1.0, n_cycles: int = 5,
                      segments_per_cycle: int = 40, dt_s: float = 0.001,
                      sweep_phases: Sequence[float] | None = (0.0, 0.25, 0.5, 0.75)
                      ) -> dict[str, Any]:
    """The half-sarcomere work loop in the protocol language, as a dict (lengths nm).

    The sinusoid L = Lm + A cos(2 pi phase) is written as ``segments_per_cycle``
    linear ``ramp_to_nm`` segments per cycle (vertices on the sine; the chord
    error is A (1 - cos(pi / N)), 0.3 % of A for N = 40). The stimulus of segment
    k is f_on * min(1, max(0, D - (k - P) % N)) with P = stim_phase * N and
    D = duty_cycle * N: exactly on/off when P and D are whole numbers, i.e. the
    stimulus phase and the duty cycle are quantized to 1/N of a cycle. Lm, A,
    f_on and stim_phase are vars (or a sweep, ``sweep_phases``) that quick
    overrides and protocol_player may change; the period and N are fixed.
    """
    N = int(segments_per_cycle)
    cos = [math.cos(2.0 * math.pi * (k + 1) / N) for k in range(N)]
    segments: list[dict[str, Any]] = []
    for c in range(int(n_cycles)):
        for k in range(N):
            seg: dict[str, Any] = {
                "duration_s": "T / N",
                "f_act": f"f_on * min(1, max(0, D - ({k} - P) % N))",
                "ramp_to_nm": f"Lm + A * {cos[k]:.12g}",
            }
            if k == 0:
                seg = {"name": f"cycle{c + 1}", **seg}
            segments.append(seg)
    vars_: dict[str, Any] = {
        "Lm": float(length_nm), "A": float(amplitude_nm), "T": 1.0 / float(frequency_hz),
        "N": N, "f_on": float(f_act_on), "D": f"{float(duty_cycle)} * N",
        "P": "stim_phase * N",
    }
    spec: dict[str, Any] = {
        "name": "workloop",
        "title": (f"Work loop: {amplitude_nm:g} nm sinusoid at {frequency_hz:g} Hz about "
                  f"{length_nm:g} nm, {duty_cycle:g}-cycle stimulus at chosen phases"),
        "description": (
            "Half-sarcomere work loop (xbridge_ros.experiments.workloop). L(t) = Lm + A cos(2 pi "
            "f t), as piecewise-linear ramps (N per cycle); the cycle starts at the longest "
            "length (phase 0), shortening during the first half. The stimulus (f_act = f_on) "
            "lasts D/N of a cycle from phase P/N = stim_phase (quantized to 1/N). Net work per "
            "cycle = -loop integral of F dL (work by the muscle > 0, counter-clockwise loop); "
            "compute it with xbridge_ros.experiments.workloop.net_work_J over the last cycle."),
        "dt_s": dt_s,
        "params": {"preset": "thesis"},
        "vars": vars_,
        "initial_length_nm": "Lm + A",
        "segments": segments,
        "t0_segment": "cycle1",
        "readout": [
            {"name": "force_max_last_cycle_start", "quantity": "force",
             "segment": f"cycle{int(n_cycles)}", "at": 0.0, "reduce": "value",
             "description": "total force at the start of the last cycle (N m^-2)"},
        ],
    }
    if sweep_phases is not None:
        spec["sweep"] = {"stim_phase": [float(p) for p in sweep_phases]}
        spec["quick"] = {"sweep": {"stim_phase": [float(sweep_phases[0])]}}
    else:
        spec["vars"] = {"stim_phase": float(stim_phase), **vars_}
    return spec


def write_workloop_protocol(path: str | Path, **kwargs: Any) -> Path:
    """Write :func:`workloop_protocol` (kwargs passed on) as YAML; returns the path."""
    import yaml

    path = Path(path)
    spec = workloop_protocol(**kwargs)
    header = ("# Work loop for protocol_player (generated by "
              "xbridge_ros.experiments.workloop.write_workloop_protocol;\n"
              "# regenerate rather than edit). "
              "See docs/extensions.md.\n")
    path.write_text(header + yaml.safe_dump(spec, sort_keys=False, width=100))
    return path


#: protocol_player parameters that play an MTU protocol (lengths in nm of MTU length)
#: onto muscle_node's ``mtu_length_cmd`` (m): value_m = 1e-9 * protocol value (nm).
MTU_PLAYER_PARAMETERS = {"length_topic": "mtu_length_cmd", "length_scale": 1e-9}


def workloop_mtu_protocol(spec: WorkLoopSpec = WorkLoopSpec(), n_hs: float = DEFAULT_N_HS,
                          area_m2: float = DEFAULT_AREA_M2,
                          tendon_slack_m: float = DEFAULT_TENDON_SLACK_M,
                          segments_per_cycle: int = 40,
                          sweep_phases: Sequence[float] | None = (0.0, 0.25, 0.5, 0.75)
                          ) -> dict[str, Any]:
    """The MTU work loop of :func:`run_workloop` in the protocol language (lengths nm of MTU).

    The same piecewise-linear sinusoid and quantized stimulus as :func:`workloop_protocol`,
    after one passive step at the longest length (segment ``start``, :func:`run_workloop`'s
    sample 0), so row j of the expansion is step j of :func:`run_workloop` (its length
    on the chord instead of the sine: the error is A (1 - cos(pi / N)) at most). Every
    length is the muscle-tendon length in nm (the protocol language's unit):
    protocol_player plays it onto muscle_node's ``mtu_length_cmd`` (m) with
    ``length_topic:=mtu_length_cmd length_scale:=1e-9`` (:data:`MTU_PLAYER_PARAMETERS`).

    Args:
        spec: frequency, amplitude (m), duty cycle, f_act_on, n_cycles (written out as
            segments), dt_s and mean length (m; None = the MTU's rest length) of the loop;
            its stim_phase is used when ``sweep_phases`` is None.
        n_hs: half-sarcomeres in series of the MTU whose rest length is the mean length.
        area_m2: its cross-sectional area, m^2 (only documented in the notes).
        tendon_slack_m: its tendon slack length, m.
        segments_per_cycle: linear ramps per cycle (N); stimulus phase and duty cycle
            are quantized to 1/N of a cycle.
        sweep_phases: stimulus phases of the sweep (variants), or None for one variant.

    Returns:
        The protocol mapping (``name: workloop_mtu``); no readout (the experiment runner
        treats lengths as half-sarcomere lengths, so it is for protocol_player only).
    """
    Lmean_m = (spec.mean_length_m if spec.mean_length_m is not None
               else n_hs * 1160e-9 + tendon_slack_m)
    N = int(segments_per_cycle)
    seg_steps = 1.0 / (spec.frequency_hz * N * spec.dt_s)
    if abs(seg_steps - round(seg_steps)) > 1e-9 * seg_steps or round(seg_steps) < 1:
        raise ValueError(f"a cycle of {spec.steps_per_cycle} steps does not split into "
                         f"{N} segments of whole steps")
    d = workloop_protocol(length_nm=Lmean_m * 1e9, amplitude_nm=spec.amplitude_m * 1e9,
                          frequency_hz=spec.frequency_hz, stim_phase=spec.stim_phase,
                          duty_cycle=spec.duty_cycle, f_act_on=spec.f_act_on,
                          n_cycles=int(spec.n_cycles), segments_per_cycle=N,
                          dt_s=spec.dt_s, sweep_phases=sweep_phases)
    d.pop("readout", None)
    # run_workloop's sample 0: one passive step at the longest length, which sets the
    # fibre/tendon split before the first cycle (muscle_node starts at the rest length)
    d["segments"].insert(0, {"name": "start", "duration_s": float(spec.dt_s), "f_act": 0.0,
                             "length_nm": "Lm + A"})
    d["name"] = "workloop_mtu"
    d["title"] = (f"MTU work loop: {spec.amplitude_m * 1e6:g} um sinusoid at "
                  f"{spec.frequency_hz:g} Hz about {Lmean_m * 1e3:g} mm, "
                  f"{spec.duty_cycle:g}-cycle stimulus at chosen phases")
    d["description"] = (
        "Muscle-tendon work loop (xbridge_ros.experiments.workloop.run_workloop as a "
        "protocol). Lengths "
        "are the MTU length in nm: one passive step at Lm + A (segment start), then L(t) = "
        "Lm + A cos(2 pi f t) as piecewise-linear ramps (N per cycle), from the longest "
        "length (phase 0). Row j is step j of run_workloop. The stimulus (f_act = f_on) "
        "lasts D/N of a cycle from phase P/N = stim_phase (quantized to 1/N). Net work per "
        "cycle = -loop integral of F dL (J with F in N and L in m; counter-clockwise > 0): "
        "xbridge_ros.experiments.workloop.net_work_J.")
    d["notes"] = (
        f"Play with protocol_player -p protocol:=workloop_mtu -p length_topic:=mtu_length_cmd "
        f"-p length_scale:=1e-9 (nm -> m) onto muscle_node -p mode:=mtu "
        f"-p n_half_sarcomeres_in_series:={float(n_hs)!r} "
        f"-p cross_section_area_m2:={float(area_m2)!r} "
        f"-p tendon_slack_length_m:={float(tendon_slack_m)!r} -p dt_s:={float(spec.dt_s)!r} "
        f"(rest MTU length {Lmean_m:.6g} m = Lm). muscle_node starts at the rest length; the "
        f"start step moves it to Lm + A.")
    return d


def write_workloop_mtu_protocol(path: str | Path, **kwargs: Any) -> Path:
    """Write :func:`workloop_mtu_protocol` (kwargs passed on) as YAML; returns the path."""
    import yaml

    path = Path(path)
    spec = workloop_mtu_protocol(**kwargs)
    header = ("# MTU work loop for protocol_player (generated by "
              "xbridge_ros.experiments.workloop.write_workloop_mtu_protocol;\n"
              "# regenerate rather than "
              "edit). Lengths: MTU length in nm; play with length_topic:=mtu_length_cmd\n"
              "# length_scale:=1e-9. See docs/extensions.md.\n")
    path.write_text(header + yaml.safe_dump(spec, sort_keys=False, width=100))
    return path


# -------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_workloop(res: dict[str, Any], spec: WorkLoopSpec, path: Path) -> None:
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    cmap = plt.get_cmap("twilight")
    for ph, run in zip(res["phases"], res["runs"]):
        n = run["steps_per_cycle"]
        L = run["mtu_length_m"][-n - 1:]
        F = run["force_N"][-n - 1:]
        ax1.plot((L - run["mean_length_m"]) * 1e6, F, color=cmap(float(ph) % 1.0), lw=1.2,
                 label=f"{ph:.2f}")
    ax1.set_xlabel("MTU length - mean (um)")
    ax1.set_ylabel("MTU force (N)")
    ax1.set_title("last-cycle loops, coloured by stimulus phase")
    ax1.legend(title="stim phase", fontsize=7, ncol=2, loc="upper left")
    ax2.axhline(0.0, color="0.6", lw=0.8)
    ax2.plot(res["phases"], res["net_work_J"] * 1e6, "o-", label="MTU")
    ax2.plot(res["phases"], res["fiber_net_work_J"] * 1e6, "x--", label="fibre")
    ax2.set_xlabel("stimulus onset phase (cycle fraction; 0 = longest length)")
    ax2.set_ylabel("net work per cycle (uJ; by the muscle > 0)")
    ax2.set_title(f"{spec.frequency_hz:g} Hz, +/-{spec.amplitude_m * 1e6:g} um, "
                  f"duty {spec.duty_cycle:g}")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fig_mtu(path: Path) -> dict[str, Any]:
    plt = _plt()
    fmax = ISOMETRIC_STRESS_N_PER_M2 * DEFAULT_AREA_M2
    fiber_m = DEFAULT_N_HS * 1160e-9
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    # (a) tendon curves
    strain = np.linspace(-0.01, 0.07, 200)
    for kind in ("linear", "degroote2016"):
        t = TendonParams(kind=kind, slack_length_m=1e-3, max_isometric_force_N=fmax)
        axs[0].plot(strain * 100, [t.force_N(1e-3 * (1 + s)) / fmax for s in strain],
                    label=kind)
    axs[0].axvline(4.9, color="0.7", lw=0.8, ls=":")
    axs[0].set_xlabel("tendon strain (%)")
    axs[0].set_ylabel("tendon force / F_max")
    axs[0].set_title("tendon force-strain curves (strain 4.9 % at F_max)")
    axs[0].legend()
    # (b) fixed-end MTU tetanus for tendon slack lengths (relative to fibre length)
    dt, T = 1e-3, 2000
    t_s = (np.arange(T) + 1) * dt
    info: dict[str, Any] = {}
    for ratio in (None, 0.1, 0.3, 1.0):
        m = default_mtu(None if ratio is None else "degroote2016",
                        tendon_slack_m=(ratio or 0.1) * fiber_m)
        L = m.rest_mtu_length_m
        F = np.empty(T)
        LF = np.empty(T)
        for k in range(T):
            r = m.step(dt, 1.0, L)
            F[k], LF[k] = r.force_N, r.fiber_length_m
        lab = "no tendon" if ratio is None else f"L_s = {ratio:g} L_fibre"
        axs[1].plot(t_s, F, label=lab)
        axs[2].plot(t_s, (LF - fiber_m) / fiber_m * 100, label=lab)
        info[lab] = {"force_at_0.1s_N": float(F[99]), "force_at_2s_N": float(F[-1]),
                     "fiber_strain_at_2s": float((LF[-1] - fiber_m) / fiber_m)}
    axs[1].set_xlabel("time (s)")
    axs[1].set_ylabel("MTU force (N)")
    axs[1].set_title("fixed-end tetanus: a compliant tendon slows force rise")
    axs[1].legend(fontsize=8)
    axs[2].set_xlabel("time (s)")
    axs[2].set_ylabel("fibre length change (% of L0 fibre)")
    axs[2].set_title("the fibre shortens as the tendon stretches")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return info


def _fig_isotonic(path: Path) -> dict[str, Any]:
    from ..core.force_control import run_isotonic_release, run_ramp_force_velocity

    plt = _plt()
    loads = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
    iso = run_isotonic_release(load_fractions=loads, release_s=1.0, window_s=(0.5, 1.0))
    v = iso["velocity_nm_per_s"]
    ramp_early = run_ramp_force_velocity(velocities_nm_per_s=v, read_s=0.025)
    ramp_long = run_ramp_force_velocity(velocities_nm_per_s=v, read_s=2.0)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    cmap = plt.get_cmap("viridis")
    for j, frac in enumerate(iso["load_fraction"]):
        a1.plot(np.r_[0, iso["t_s"]] * 1e3, np.r_[iso["length_nm"], iso["hs_length_nm"][:, j]],
                color=cmap(frac), label=f"{frac:.1f}")
    a1.axvspan(iso["window_s"][0] * 1e3, iso["window_s"][1] * 1e3, color="0.9")
    a1.set_xlabel("time after release (ms)")
    a1.set_ylabel("half-sarcomere length (nm)")
    a1.set_title("isotonic releases from L0 (load / F_iso); fit window shaded")
    a1.legend(fontsize=7, ncol=2)
    a2.plot(v, iso["load_fraction"], "o-", label="isotonic release (lab method)")
    for r, mk in ((ramp_long, "s--"), (ramp_early, "^:")):
        a2.plot(r["velocity_nm_per_s"], r["force_N_per_m2"] / r["force_iso_N_per_m2"], mk,
                label=f"ramp, force read {r['read_s'] * 1e3:g} ms in")
    a2.set_xlabel("shortening velocity (nm/s per half-sarcomere)")
    a2.set_ylabel("force / isometric force")
    a2.set_title("force-velocity: ramps agree once they reach steady state")
    a2.set_ylim(-0.05, 1.05)
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return {"isotonic_load_fraction": iso["load_fraction"].tolist(),
            "isotonic_velocity_nm_per_s": v.tolist(),
            "ramp_2s_force_fraction": (ramp_long["force_N_per_m2"]
                                       / ramp_long["force_iso_N_per_m2"]).tolist(),
            "ramp_25ms_force_fraction": (ramp_early["force_N_per_m2"]
                                         / ramp_early["force_iso_N_per_m2"]).tolist()}


def _fig_calcium(path: Path) -> dict[str, Any]:
    from ..core.activation import run_calcium_steps

    plt = _plt()
    res = run_calcium_steps(calcium_levels_M=(5e-6, 1e-5, 2e-5, 5e-5, 2e-4), on_s=1.0,
                            off_s=0.6)
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    cmap = plt.get_cmap("plasma")
    for j, ca in enumerate(res["calcium_M"]):
        col = cmap(j / len(res["calcium_M"]))
        lab = f"{ca * 1e6:g} uM"
        axs[0].plot(res["t_s"], res["f_act"][:, j], color=col, label=lab)
        axs[1].plot(res["t_s"], res["force_N_per_m2"][:, j] / 1e3, color=col, label=lab)
        axs[1].plot([res["on_s"]], [res["force_direct_N_per_m2"][j] / 1e3], "k+", ms=9)
    axs[0].set_xlabel("time (s)")
    axs[0].set_ylabel("activated fraction f_act")
    axs[0].set_title("calcium on 0-1 s: f_act (k_on 1e6/M/s, k_off 20/s)")
    axs[0].legend(fontsize=8)
    axs[1].set_xlabel("time (s)")
    axs[1].set_ylabel("isometric force at L0 (kN m^-2)")
    axs[1].set_title("force rises then is steady (+: direct activation)")
    pca = np.linspace(7, 3, 60)
    act = CalciumActivation()
    axs[2].plot(pca, act.steady_state(10.0 ** -pca), label="steady f_act")
    axs[2].plot(-np.log10(res["calcium_M"]), res["force_N_per_m2"][int(res["on_s"] / 1e-3) - 1]
                / ISOMETRIC_STRESS_N_PER_M2, "o", label="force / F_iso at 1 s")
    axs[2].invert_xaxis()
    axs[2].set_xlabel("pCa")
    axs[2].set_ylabel("fraction")
    axs[2].set_title("steady state: K_d = k_off / k_on = 20 uM")
    axs[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    n_on = int(round(res["on_s"] / 1e-3))
    return {"calcium_M": res["calcium_M"].tolist(),
            "f_act_steady": np.asarray(res["f_act_steady"]).tolist(),
            "f_act_at_1s": res["f_act"][n_on - 1].tolist(),
            "force_at_1s_N_per_m2": res["force_N_per_m2"][n_on - 1].tolist(),
            "force_direct_N_per_m2": res["force_direct_N_per_m2"].tolist()}


def make_docs_figures(out_dir: str | Path = "docs/figures") -> dict[str, Any]:
    """Write the figures of ``docs/extensions.md`` into out_dir.

    ``ext_mtu.png``, ``ext_isotonic.png``, ``ext_calcium.png`` and ``ext_workloop.png``
    (with ``ext_workloop.csv`` / ``.json``). Returns the numbers each figure shows
    (also written to ``ext_figures_summary.json``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    info: dict[str, Any] = {"mtu": _fig_mtu(out / "ext_mtu.png"),
                            "isotonic": _fig_isotonic(out / "ext_isotonic.png"),
                            "calcium": _fig_calcium(out / "ext_calcium.png")}
    wl = run_workloop_sweep(out, stem="ext_workloop")
    info["workloop"] = {"phases": wl["phases"].tolist(), "net_work_J": wl["net_work_J"].tolist(),
                        "fiber_net_work_J": wl["fiber_net_work_J"].tolist(),
                        "mean_power_W": wl["mean_power_W"].tolist()}
    (out / "ext_figures_summary.json").write_text(json.dumps(info, indent=2) + "\n")
    return info


if __name__ == "__main__":  # pragma: no cover - python -m xbridge_ros.experiments.workloop [DIR]
    import sys

    print(json.dumps(make_docs_figures(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"),
                     indent=1))
