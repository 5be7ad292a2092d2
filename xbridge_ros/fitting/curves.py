"""Steady-state force-velocity of a parameter set, and the figures of a fitted preset.

Force-velocity here is the *steady state*: by long constant-velocity ramps (the protocol
of :class:`~xbridge_ros.fitting.targets.ForceVelocityTarget`, run as one batch:
:mod:`xbridge_ros.experiments.steady_state`, whose names this module re-exports) or by
isotonic releases (:func:`xbridge_ros.core.force_control.run_isotonic_release`, the lab
method), never a force read 25 ms into a 50 ms ramp (a transient of bridge elasticity,
which scales as 1 / ramp duration; MODEL_SPEC "Rates").

:func:`preset_figures` computes what ``docs/fitting.md`` and
``docs/figures/skeletal_fast_summary.json`` report for a preset: steady-state Vmax,
force-velocity error against the DeGroote-Fregly curve over 0..Vmax, isometric stress,
the short-range-stiffness peak of a first stretch, its loss on a second, its recovery time
constant with rest, the elastic drop on small steps and the time-step convergence.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.hill import HillMuscle
from ..core.model import HalfSarcomereBatch
from ..core.params import HalfSarcomereParams
from ..experiments.steady_state import (  # noqa: F401  (re-exported: their old home)
    ZERO_FORCE_FRACTION,
    steady_force_velocity,
    steady_ramp_seconds,
    steady_state_vmax_L0_per_s,
)


def hill_error(params: HalfSarcomereParams, v_max_L0_per_s: float = 10.0, n: int = 21,
               dt_s: float | None = None, backend: str = "auto") -> dict[str, Any]:
    """Steady-state F/F_iso against the DeGroote-Fregly curve over 0..Vmax (n velocities)."""
    v = np.linspace(0.0, v_max_L0_per_s, n)
    fv = steady_force_velocity(params, v, dt_s, backend=backend)
    hill = np.asarray(HillMuscle(L0_nm=params.optimal_length_nm,
                                 v_max_L0_per_s=v_max_L0_per_s).force_velocity(v))
    err = fv["force_over_isometric"] - hill
    return {"velocity_L0_per_s": v.tolist(),
            "model_force_over_isometric": fv["force_over_isometric"].tolist(),
            "hill_force_over_isometric": hill.tolist(),
            "rms_error": float(np.sqrt(np.mean(err ** 2))),
            "max_abs_error": float(np.max(np.abs(err))),
            "force_iso_N_per_m2": fv["force_iso_N_per_m2"]}


# ------------------------------------------------------------------ experiments
def protocol_variant(name: str, params: dict[str, Any] | None = None, dt_s: float | None = None,
                     vars_: dict[str, Any] | None = None, sweep: dict[str, Any] | None = None,
                     quick: bool = False):
    """A protocol of config/protocols with its params, dt_s, vars or sweep changed.

    ``params`` entries replace the protocol's (a ``preset`` key replaces the whole
    mapping's preset and keeps the protocol's other entries, e.g. a force offset).
    """
    import copy

    from ..core.protocols import load_protocol, spec_from_dict

    spec = load_protocol(name, quick=quick)
    raw = copy.deepcopy(spec.raw)
    raw.pop("quick", None)
    if params:
        base = dict(raw.get("params") or {})
        base.update(params)
        raw["params"] = base
    if dt_s is not None:
        raw["dt_s"] = float(dt_s)
    if vars_:
        raw["vars"] = {**(raw.get("vars") or {}), **vars_}
    if sweep:
        raw["sweep"] = {**(raw.get("sweep") or {}), **sweep}
    return spec_from_dict(raw, source=f"{spec.source} (modified)", default_name=spec.name)


def run_variant(spec) -> Any:
    """Run a protocol spec as :func:`xbridge_ros.experiments.thesis.run_experiment` does
    (no files)."""
    from ..experiments.thesis import ANALYSES, analyze_generic, run_protocol

    run = run_protocol(spec, progress=False)
    run.summary = ANALYSES.get(spec.analysis or "", analyze_generic)(run)
    return run


def recovery_time_constant_s(rest_s: Any, excess_third: Any, excess_first: float) -> float:
    """Rest after which the third stretch's peak excess has regained 63.2 % (1 - 1/e) of
    what the second stretch lost: interpolated in the rest times (nan if never)."""
    rest = np.asarray(rest_s, dtype=float)
    ex = np.asarray(excess_third, dtype=float)
    goal = ex[0] + (1.0 - math.exp(-1.0)) * (excess_first - ex[0])
    if excess_first <= ex[0]:
        return 0.0  # nothing lost on the second stretch: nothing to recover
    above = np.flatnonzero(ex >= goal)
    if above.size == 0:
        return math.nan
    j = int(above[0])
    if j == 0:
        return float(rest[0])
    return float(rest[j - 1] + (goal - ex[j - 1]) * (rest[j] - rest[j - 1]) / (ex[j] - ex[j - 1]))


def history_figures(params_map: dict[str, Any], dt_s: float, rest_s: list[float],
                    pre_hold_s: float = 1.0) -> dict[str, Any]:
    """The history experiment (three stretches at 118.2 nm/s) at the given rests."""
    spec = protocol_variant("history", params_map, dt_s,
                            vars_={"pre_hold_s": pre_hold_s, "max_rest_s": max(rest_s)},
                            sweep={"rest_s": list(rest_s)})
    s = run_variant(spec).summary
    tau = recovery_time_constant_s(s["rest_s"], s["peak_excess_third_N_per_m2"],
                                   s["peak_excess_first_N_per_m2"])
    return {"rest_s": s["rest_s"],
            "first_stretch_peak_N_per_m2": s["initial_peak_first_N_per_m2"],
            "first_stretch_peak_excess_N_per_m2": s["peak_excess_first_N_per_m2"],
            "second_stretch_peak_excess_N_per_m2": s["peak_excess_second_N_per_m2"],
            "third_stretch_peak_excess_N_per_m2": s["peak_excess_third_N_per_m2"],
            "second_stretch_loses_peak": bool(
                s["peak_excess_second_N_per_m2"] < 0.9 * s["peak_excess_first_N_per_m2"]),
            "recovery_time_constant_s": tau}


def dt_convergence(params_map: dict[str, Any], names: tuple[str, ...], dt_s: float,
                   fine_dt_s: float) -> dict[str, Any]:
    """Force differences between dt_s and fine_dt_s on each experiment (quick form).

    ``readouts_relative``: the largest difference of the experiment's force readouts (the
    results it reports: forces at its read points, peaks, holds), over every variant, as a
    fraction of the largest |force| of the fine run. ``traces_relative``: the same over
    every step of dt_s of the whole force traces (stricter: it includes the first
    milliseconds after an activation step, where attachment with A held over a step lags).
    """
    out: dict[str, Any] = {}
    k = int(round(dt_s / fine_dt_s))
    force_quantities = ("force", "force_active", "force_passive")
    for name in names:
        from ..experiments.thesis import run_protocol

        runs = [run_protocol(protocol_variant(name, params_map, d, quick=True), progress=False)
                for d in (dt_s, fine_dt_s)]
        a = runs[0].outputs["force"]
        b = runs[1].outputs["force"][k - 1::k][:a.shape[0]]
        scale = float(np.max(np.abs(b))) or 1.0
        worst, which = 0.0, None
        for r in runs[0].spec.readouts:
            if r.quantity in force_quantities:
                d = float(np.nanmax(np.abs(runs[0].readouts[r.name] - runs[1].readouts[r.name])))
                if d >= worst:
                    worst, which = d, r.name
        out[name] = {"max_abs_force_N_per_m2": scale,
                     "readouts_max_abs_difference_N_per_m2": worst,
                     "readouts_relative": worst / scale, "worst_readout": which,
                     "traces_max_abs_difference_N_per_m2": float(np.max(np.abs(a - b))),
                     "traces_relative": float(np.max(np.abs(a - b))) / scale}
    return out


# ------------------------------------------------------------------ a preset's figures
#: Experiments whose time-step convergence the preset figures check (quick forms).
CONVERGENCE_EXPERIMENTS = ("force_length", "force_velocity", "ramp_hold_velocity",
                           "ramp_hold_length", "small_steps", "history")
#: Rest times (s) of the history experiment for a fast preset.
FAST_REST_S = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0]


def force_length_error(params: HalfSarcomereParams, lengths_nm: Any, dt_s: float,
                       settle_s: float = 0.3) -> dict[str, Any]:
    """Isometric F/F_iso(L0) against the DeGroote-Fregly active force-length curve."""
    L = np.asarray(lengths_nm, dtype=float)
    cells = np.append(L, params.optimal_length_nm)
    n = int(round(settle_s / dt_s))
    out = HalfSarcomereBatch(params, n_cells=cells.size, initial_length_nm=cells).run(
        dt_s, np.ones((n, cells.size)), np.broadcast_to(cells, (n, cells.size)))
    F = out["force"][-1]
    model = F[:-1] / F[-1]
    hill = np.asarray(HillMuscle(L0_nm=params.optimal_length_nm).active_force_length(L))
    return {"length_nm": L.tolist(), "model_force_over_isometric": model.tolist(),
            "hill_force_over_isometric": hill.tolist(),
            "rms_error": float(np.sqrt(np.mean((model - hill) ** 2))),
            "max_abs_error": float(np.max(np.abs(model - hill)))}


def isotonic_check(params: HalfSarcomereParams, dt_s: float,
                   loads: tuple[float, ...] = (0.3, 0.5, 0.7)) -> dict[str, Any]:
    """Isotonic releases (force control, the lab method) at a few loads, against the
    DeGroote-Fregly velocity at the same load.

    The release starts at the long end of the force-length plateau (thin filament + bare
    zone, 1200 nm for the thesis filaments) and the velocity is fitted 10..25 ms after it,
    so that the half-sarcomere shortens across the plateau (full overlap) while it is
    measured; loads below 0.3 shorten too fast to stay on the 80 nm plateau that long.
    """
    from ..core.force_control import run_isotonic_release
    from ..core.hill import force_velocity_inverse

    start = params.thin_filament_nm + params.bare_zone_nm
    r = run_isotonic_release(params, load_fractions=loads, dt_s=dt_s, settle_s=0.2,
                             release_s=0.025, window_s=(0.01, 0.025), length_nm=start)
    v = r["velocity_nm_per_s"] / params.optimal_length_nm
    hill_v = -np.asarray(force_velocity_inverse(np.asarray(loads))) * 10.0
    return {"load_fraction": list(loads), "start_length_nm": start,
            "window_s": [0.01, 0.025], "velocity_L0_per_s": v.tolist(),
            "hill_velocity_L0_per_s": hill_v.tolist(), "slack": r["slack"].tolist()}


def preset_figures(name: str, fine_dt_s: float = 1e-5, v_max_L0_per_s: float = 10.0,
                   quick: bool = False) -> dict[str, Any]:
    """What docs/fitting.md reports for a preset (see the module docstring).

    ``quick`` skips the slow parts (history, small steps, isotonic releases, convergence
    on the experiments) and keeps those the tests recompute.
    """
    from ..core.params import preset

    p = preset(name)
    dt = p.recommended_dt_s or 1e-3
    fv = hill_error(p, v_max_L0_per_s, n=21, dt_s=dt)
    fv_fine = hill_error(p, v_max_L0_per_s, n=21, dt_s=fine_dt_s)
    lengthening = steady_force_velocity(p, [-0.5, -1.0, -5.0], dt)["force_over_isometric"]
    out: dict[str, Any] = {
        "preset": name, "recommended_dt_s": p.recommended_dt_s, "dt_s": dt,
        "isometric_stress_N_per_m2": fv["force_iso_N_per_m2"],
        "steady_state_max_shortening_velocity_L0_per_s": steady_state_vmax_L0_per_s(p, dt),
        "steady_state_force_velocity": fv,
        "steady_state_force_velocity_fine_dt": {
            "dt_s": fine_dt_s,
            "max_abs_difference_from_dt": float(np.max(np.abs(
                np.subtract(fv["model_force_over_isometric"],
                            fv_fine["model_force_over_isometric"]))))},
        "lengthening_force_over_isometric": {
            "velocity_L0_per_s": [-0.5, -1.0, -5.0], "model": lengthening.tolist(),
            "hill": np.asarray(HillMuscle().force_velocity([-0.5, -1.0, -5.0])).tolist()},
        "force_length": force_length_error(
            p, [700, 800, 900, 1000, 1080, 1160, 1250, 1350, 1450, 1550, 1650, 1750], dt),
    }
    if quick:
        return out
    out["isotonic_releases"] = isotonic_check(p, dt)
    out["history"] = history_figures({"preset": name}, dt, FAST_REST_S, pre_hold_s=0.5)
    ss = run_variant(protocol_variant("small_steps", {"preset": name}, dt)).summary
    out["small_steps"] = {k: ss[k] for k in (
        "step_nm", "force_before_N_per_m2", "force_drop_per_nm_N_per_m2",
        "expected_drop_per_nm_N_per_m2", "max_f_bound_change_during_step",
        "recovered_fraction_at_end")}
    out["dt_convergence"] = dt_convergence({"preset": name}, CONVERGENCE_EXPERIMENTS, dt,
                                           fine_dt_s)
    return out


def thesis_reference() -> dict[str, Any]:
    """The thesis preset's history and small-step figures, for comparison."""
    h = history_figures({"preset": "thesis"}, 1e-3, [0.0, 1.0, 2.0, 3.0, 5.0, 10.0])
    ss = run_variant(protocol_variant("small_steps", {"preset": "thesis"})).summary
    return {"history": h, "small_steps_force_drop_per_nm_N_per_m2":
            ss["force_drop_per_nm_N_per_m2"],
            "steady_state_max_shortening_velocity_L0_per_s":
            steady_state_vmax_L0_per_s(preset_thesis())}


def preset_thesis() -> HalfSarcomereParams:
    from ..core.params import preset

    return preset("thesis")


def main(argv: list[str] | None = None) -> int:
    """``python -m xbridge_ros.fitting.curves PRESET --out FILE.json``: the figures."""
    import argparse
    import json

    from .report import _clean

    ap = argparse.ArgumentParser(description="figures of a fitted preset (JSON)")
    ap.add_argument("preset")
    ap.add_argument("--out", required=True)
    ap.add_argument("--fine-dt", type=float, default=1e-5)
    a = ap.parse_args(argv)
    data = preset_figures(a.preset, a.fine_dt)
    data["thesis_reference"] = thesis_reference()
    with open(a.out, "w") as h:
        h.write(json.dumps(_clean(data), indent=2) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
