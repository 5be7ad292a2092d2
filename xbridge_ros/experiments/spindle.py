"""The spindle experiment: history-dependent initial burst and velocity scaling (ROS-free).

:func:`run_spindle_experiment` runs two protocols on the two-fiber spindle of
:mod:`xbridge_ros.core.spindle` and writes CSV, a JSON summary and a PNG figure:

(a) **History** (MODEL_SPEC "History", the thesis's ramp-release protocol):
    from 1130 nm, three ramp-release cycles at 118.2 nm/s (0.6 s up, 0.6 s
    down); the first two back to back, the third after a rest of 0..10 s. One
    spindle per rest value, all in one batch. Measured: the Ia *initial burst*
    at each stretch onset, the peak Ia rate within ``BURST_WINDOW_S`` of the
    onset, and how it depends on the rest before the third stretch.
(b) **Velocity**: after the same 3 s rest at 1130 nm, one ramp stretch of
    70.92 nm (the history protocol's amplitude) at several velocities, then a
    hold. Measured: the dynamic response (mean Ia over the last 20 % of the ramp),
    the peak, and the static response 0.5 s into the hold.
(c) **Fusimotor drive**: the 118.2 nm/s ramp-hold of (b) with no drive, with gamma
    dynamic ``GAMMA_TEST`` alone and with gamma static ``GAMMA_TEST`` alone (drive
    held through settle and protocol). Measured: resting, peak, late-ramp and
    hold rates and the dynamic index (late-ramp Ia minus Ia 0.5 s into the hold,
    Crowe and Matthews' measure).

Every spindle starts from rest (no bound heads) and settles isometrically for
``SETTLE_S`` before the protocol, so the first stretch meets fully formed
resting cross-bridges.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.spindle import SpindleBatch, SpindleParams

DT_S = 1e-3
START_NM = 1130.0
VELOCITY_NM_PER_S = 118.2
RAMP_S = 0.6
SETTLE_S = 3.0
HOLD_AFTER_S = 0.5
#: The initial burst is the peak Ia rate within this time after a stretch onset, s.
BURST_WINDOW_S = 0.05
REST_S_FULL = tuple(float(r) for r in range(11))
REST_S_QUICK = (0.0, 2.0, 4.0, 6.0, 10.0)
VELOCITIES_FULL = (30.0, 60.0, 118.2, 240.0, 480.0)
VELOCITIES_QUICK = (30.0, 118.2, 480.0)
VELOCITY_HOLD_S = 1.0
#: Fusimotor drive (fraction 0..1) of the gamma-dynamic and gamma-static runs of (c).
GAMMA_TEST = 0.5


# ------------------------------------------------------------------ protocols
def history_commands(rest_s: Sequence[float], dt_s: float = DT_S
                     ) -> tuple[np.ndarray, list[list[int]]]:
    """Length commands (steps x spindles, nm) of the history protocol for each rest,
    and each variant's three stretch-onset step indices. Shorter variants are
    padded with a hold at 1130 nm."""
    n_ramp = int(round(RAMP_S / dt_s))
    up = START_NM + VELOCITY_NM_PER_S * dt_s * np.arange(1, n_ramp + 1)
    down = up[-1] - VELOCITY_NM_PER_S * dt_s * np.arange(1, n_ramp + 1)
    down[-1] = START_NM
    cycle = np.concatenate([up, down])
    n_hold_end = int(round(HOLD_AFTER_S / dt_s))
    columns, onsets = [], []
    for rest in rest_s:
        n_rest = int(round(float(rest) / dt_s))
        col = np.concatenate([cycle, cycle, np.full(n_rest, START_NM), cycle,
                              np.full(n_hold_end, START_NM)])
        columns.append(col)
        onsets.append([0, cycle.size, 2 * cycle.size + n_rest])
    n = max(c.size for c in columns)
    L = np.full((n, len(columns)), START_NM)
    for j, c in enumerate(columns):
        L[:c.size, j] = c
    return L, onsets


def velocity_commands(velocities: Sequence[float], amplitude_nm: float | None = None,
                      dt_s: float = DT_S) -> tuple[np.ndarray, list[int]]:
    """Length commands (steps x spindles, nm) of ramp-hold stretches at each velocity
    (nm/s) by the same amplitude, and each ramp's length in steps (onset at step 0)."""
    amp = VELOCITY_NM_PER_S * RAMP_S if amplitude_nm is None else float(amplitude_nm)
    n_hold = int(round(VELOCITY_HOLD_S / dt_s))
    cols, n_ramps = [], []
    for v in velocities:
        n_ramp = max(1, int(round(amp / float(v) / dt_s)))
        ramp = START_NM + amp * np.arange(1, n_ramp + 1) / n_ramp
        cols.append(np.concatenate([ramp, np.full(n_hold, START_NM + amp)]))
        n_ramps.append(n_ramp)
    n = max(c.size for c in cols)
    L = np.empty((n, len(cols)))
    for j, c in enumerate(cols):
        L[:c.size, j] = c
        L[c.size:, j] = c[-1]
    return L, n_ramps


def run_batch(L: np.ndarray, params: SpindleParams | None = None,
              gamma_dynamic: float | Sequence[float] = 0.0,
              gamma_static: float | Sequence[float] = 0.0,
              dt_s: float = DT_S, settle_s: float = SETTLE_S) -> dict[str, np.ndarray]:
    """Play length commands L (steps x spindles, nm) after an isometric settle of
    settle_s (s) at 1130 nm; returns traces (steps x spindles) of every spindle output.

    Args:
        L: muscle half-sarcomere length commands, nm, shape (steps, spindles).
        params: spindle parameters (default ``SpindleParams()``).
        gamma_dynamic: gamma dynamic drive, fraction 0..1 (scalar or one per spindle).
        gamma_static: gamma static drive, fraction 0..1 (scalar or one per spindle).
        dt_s: time step, s.
        settle_s: isometric hold before the protocol, s.
    """
    n_steps, n = L.shape
    sp = SpindleBatch(params, n, initial_length_nm=START_NM)
    rest = sp.settle(settle_s, dt_s, START_NM, gamma_dynamic, gamma_static)
    keys = ("ia_rate_spikes_per_s", "ii_rate_spikes_per_s", "bag_force", "chain_force",
            "bag_yank", "dynamic_drive", "static_drive", "bag_length", "chain_length",
            "bag_slack")
    out = {k: np.empty((n_steps, n)) for k in keys}
    for i in range(n_steps):
        r = sp.step(dt_s, L[i], gamma_dynamic, gamma_static)
        for k in keys:
            out[k][i] = getattr(r, k)
    out["time_s"] = np.arange(1, n_steps + 1) * dt_s
    out["resting_ia_spikes_per_s"] = rest.ia_rate_spikes_per_s.copy()
    out["resting_ii_spikes_per_s"] = rest.ii_rate_spikes_per_s.copy()
    out["cmd_length_nm"] = L
    return out


# ------------------------------------------------------------------- analysis
def history_analysis(rest_s: Sequence[float], params: SpindleParams | None = None,
                     gamma_dynamic: float = 0.0, gamma_static: float = 0.0,
                     dt_s: float = DT_S) -> dict[str, Any]:
    """Run protocol (a); return traces and the burst of each stretch of each variant.

    Args:
        rest_s: rests before the third stretch, s (one spindle each).
        params: spindle parameters (default ``SpindleParams()``).
        gamma_dynamic: gamma dynamic drive, fraction 0..1, held throughout.
        gamma_static: gamma static drive, fraction 0..1, held throughout.
        dt_s: time step, s.

    Returns ``burst_spikes_per_s``, ``late_ramp_spikes_per_s`` (mean of the last
    20 % of the ramp) and ``ramp_peak_spikes_per_s`` (maximum over the ramp), all
    variants x 3 stretches in spikes/s, ``ramp_peak_time_s`` (time of that
    maximum from the onset, s) and ``bag_slack_after_second_s`` (s the bag fiber stays
    slack after the second release ends, measured in the longest-rest variant).
    """
    L, onsets = history_commands(rest_s, dt_s)
    tr = run_batch(L, params, gamma_dynamic, gamma_static, dt_s)
    w = max(1, int(round(BURST_WINDOW_S / dt_s)))
    n_ramp = int(round(RAMP_S / dt_s))
    ia = tr["ia_rate_spikes_per_s"]
    bursts = np.array([[float(ia[o:o + w, j].max()) for o in onsets[j]]
                       for j in range(len(rest_s))])
    # Ia during the last 20 % of each ramp: the part of the response set by velocity
    late = np.array([[float(ia[o + int(0.8 * n_ramp):o + n_ramp, j].mean())
                      for o in onsets[j]] for j in range(len(rest_s))])
    # the peak over the whole ramp and its time from onset: after a release the bag
    # fiber is slack and its response comes late, when it takes up the slack
    ramp_peak = np.array([[float(ia[o:o + n_ramp, j].max()) for o in onsets[j]]
                          for j in range(len(rest_s))])
    ramp_peak_t = np.array([[float((np.argmax(ia[o:o + n_ramp, j]) + 1) * dt_s)
                             for o in onsets[j]] for j in range(len(rest_s))])
    # slack of the bag fiber after the end of the second release (longest rest)
    j = int(np.argmax(rest_s))
    end2 = onsets[j][1] + 2 * n_ramp
    slack = tr["bag_slack"][end2:, j] > 0.5
    taut = np.flatnonzero(~slack)
    slack_s = float(taut[0] * dt_s) if taut.size else float(slack.size * dt_s)
    return {"rest_s": [float(r) for r in rest_s], "onsets": onsets, "traces": tr,
            "burst_spikes_per_s": bursts, "late_ramp_spikes_per_s": late,
            "ramp_peak_spikes_per_s": ramp_peak, "ramp_peak_time_s": ramp_peak_t,
            "bag_slack_after_second_s": slack_s}


def velocity_analysis(velocities: Sequence[float], params: SpindleParams | None = None,
                      gamma_dynamic: float | Sequence[float] = 0.0,
                      gamma_static: float | Sequence[float] = 0.0,
                      dt_s: float = DT_S) -> dict[str, Any]:
    """Run protocol (b); return traces and the dynamic and static responses.

    Args:
        velocities: stretch velocities, nm/s (one spindle each; 70.92 nm ramps).
        params: spindle parameters (default ``SpindleParams()``).
        gamma_dynamic: gamma dynamic drive, fraction 0..1 (scalar or one per spindle).
        gamma_static: gamma static drive, fraction 0..1 (scalar or one per spindle).
        dt_s: time step, s.

    Returns per velocity (spikes/s): ``dynamic_ia`` (mean of the last 20 % of the
    ramp), ``peak_ia`` (maximum during the ramp), ``static_ia`` (0.5 s into the
    hold), ``dynamic_ii``, ``static_ii``, ``dynamic_index_ia`` (dynamic minus static)
    and the resting rates before the stretch.
    """
    L, n_ramps = velocity_commands(velocities, dt_s=dt_s)
    tr = run_batch(L, params, gamma_dynamic, gamma_static, dt_s)
    ia = tr["ia_rate_spikes_per_s"]
    ii = tr["ii_rate_spikes_per_s"]
    h = int(round(0.5 / dt_s))
    dyn, peak, static, ii_dyn, ii_static = [], [], [], [], []
    for j, n in enumerate(n_ramps):
        a = min(int(0.8 * n), n - 1)
        dyn.append(float(ia[a:n, j].mean()))
        peak.append(float(ia[:n, j].max()))
        static.append(float(ia[n + h - 1, j]))
        ii_dyn.append(float(ii[a:n, j].mean()))
        ii_static.append(float(ii[n + h - 1, j]))
    return {"velocities_nm_per_s": [float(v) for v in velocities], "n_ramps": n_ramps,
            "traces": tr, "dynamic_ia_spikes_per_s": dyn, "peak_ia_spikes_per_s": peak,
            "static_ia_spikes_per_s": static, "dynamic_ii_spikes_per_s": ii_dyn,
            "static_ii_spikes_per_s": ii_static,
            "dynamic_index_ia_spikes_per_s": [d - s for d, s in zip(dyn, static)],
            "resting_ia_spikes_per_s": [float(x) for x in tr["resting_ia_spikes_per_s"]],
            "resting_ii_spikes_per_s": [float(x) for x in tr["resting_ii_spikes_per_s"]]}


FUSIMOTOR_CONDITIONS = (("none", 0.0, 0.0), ("gamma_dynamic", GAMMA_TEST, 0.0),
                        ("gamma_static", 0.0, GAMMA_TEST))


def fusimotor_analysis(params: SpindleParams | None = None,
                       velocity_nm_per_s: float = VELOCITY_NM_PER_S,
                       dt_s: float = DT_S) -> dict[str, Any]:
    """Run protocol (c): one ramp-hold per condition of ``FUSIMOTOR_CONDITIONS``.

    Args:
        params: spindle parameters (default ``SpindleParams()``).
        velocity_nm_per_s: stretch velocity, nm/s (70.92 nm ramp, then a 1 s hold).
        dt_s: time step, s.

    Returns the :func:`velocity_analysis` measures, one entry per condition, plus
    ``conditions`` (names) and the drives.
    """
    names = [c[0] for c in FUSIMOTOR_CONDITIONS]
    gd = np.array([c[1] for c in FUSIMOTOR_CONDITIONS])
    gs = np.array([c[2] for c in FUSIMOTOR_CONDITIONS])
    res = velocity_analysis([velocity_nm_per_s] * len(names), params, gd, gs, dt_s)
    res.update(conditions=names, gamma_dynamic=gd.tolist(), gamma_static=gs.tolist())
    return res


# -------------------------------------------------------------------- outputs
def _write_csv(path: Path, header: Sequence[str], rows) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows:
            w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])


def _write_traces(out: Path, hist: dict[str, Any], vel: dict[str, Any]) -> None:
    tr, vt = hist["traces"], vel["traces"]
    step = 5   # every 5th step of the traces (5 ms) keeps the CSV small
    rows = []
    for j, r in enumerate(hist["rest_s"]):
        for i in range(0, tr["time_s"].size, step):
            rows.append([r, float(tr["time_s"][i]), float(tr["cmd_length_nm"][i, j]),
                         float(tr["bag_force"][i, j]), float(tr["chain_force"][i, j]),
                         float(tr["bag_yank"][i, j]),
                         float(tr["ia_rate_spikes_per_s"][i, j]),
                         float(tr["ii_rate_spikes_per_s"][i, j])])
    _write_csv(out / "spindle_history.csv",
               ["rest_s", "time_s", "cmd_length_nm", "bag_force_N_per_m2",
                "chain_force_N_per_m2", "bag_yank_N_per_m2_per_s", "ia_spikes_per_s",
                "ii_spikes_per_s"], rows)
    rows = []
    for j, v in enumerate(vel["velocities_nm_per_s"]):
        for i in range(0, vt["time_s"].size, step):
            rows.append([v, float(vt["time_s"][i]), float(vt["cmd_length_nm"][i, j]),
                         float(vt["bag_force"][i, j]), float(vt["chain_force"][i, j]),
                         float(vt["ia_rate_spikes_per_s"][i, j]),
                         float(vt["ii_rate_spikes_per_s"][i, j])])
    _write_csv(out / "spindle_velocity.csv",
               ["velocity_nm_per_s", "time_s", "cmd_length_nm", "bag_force_N_per_m2",
                "chain_force_N_per_m2", "ia_spikes_per_s", "ii_spikes_per_s"], rows)


def _figure(path: Path, hist: dict[str, Any], vel: dict[str, Any],
            fus: dict[str, Any]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    tr = hist["traces"]
    t = tr["time_s"]
    rests = hist["rest_s"]
    ia = tr["ia_rate_spikes_per_s"]
    fig, ax = plt.subplots(2, 4, figsize=(17, 7.5), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    wanted = [r for r in (0.0, 2.0, 3.0, 4.0, 6.0, 10.0) if r in rests]
    show = [rests.index(r) for r in wanted] if len(wanted) >= 2 else list(range(len(rests)))
    for k, j in enumerate(show):
        c = cmap(k / max(1, len(show) - 1))
        lab = f"rest {rests[j]:g} s"
        ax[0, 0].plot(t, tr["cmd_length_nm"][:, j], color=c, lw=0.8, label=lab)
        ax[0, 1].plot(t, tr["bag_force"][:, j] / 1e3, color=c, lw=0.8, label=lab)
        ax[0, 2].plot(t, ia[:, j], color=c, lw=0.8)
    ax[0, 1].plot(t, tr["chain_force"][:, show[-1]] / 1e3, color="0.5", lw=0.8, ls="--",
                  label=f"chain, rest {rests[show[-1]]:g} s")
    ax[0, 0].set(title="(a) history protocol: muscle length command", xlabel="time (s)",
                 ylabel="half-sarcomere length (nm)")
    ax[0, 0].legend(fontsize=7, ncol=2, loc="lower right")
    ax[0, 1].set(title="intrafusal fibre force (bag solid, chain dashed)", xlabel="time (s)",
                 ylabel="force (kN m$^{-2}$)")
    ax[0, 1].legend(fontsize=7, loc="upper right")
    ax[0, 2].set(title="Ia firing", xlabel="time (s)", ylabel="Ia rate (spikes/s)")
    # Ia aligned on the stretch onsets
    n_pre = int(round(0.1 / DT_S))
    n_post = int(round(RAMP_S / DT_S))
    rel = (np.arange(-n_pre, n_post) + 1) * DT_S

    def aligned(j: int, k: int) -> np.ndarray:
        o = hist["onsets"][j][k]
        seg = np.full(rel.size, np.nan)
        lo = max(0, o - n_pre)
        part = ia[lo:o + n_post, j]
        seg[lo - (o - n_pre):lo - (o - n_pre) + part.size] = part
        return seg

    ax[0, 3].plot(rel, aligned(0, 0), color="k", lw=1.6, label="1st stretch (after 3 s)")
    ax[0, 3].plot(rel, aligned(0, 1), color="r", lw=1.0, ls=":", label="2nd stretch")
    for k, j in enumerate(show):
        ax[0, 3].plot(rel, aligned(j, 2), color=cmap(k / max(1, len(show) - 1)), lw=0.8,
                      label=f"3rd, rest {rests[j]:g} s")
    ax[0, 3].set(title="Ia at stretch onset (ramp of 0.6 s)", xlabel="time from onset (s)",
                 ylabel="Ia rate (spikes/s)", xlim=(rel[0], rel[-1]))
    ax[0, 3].legend(fontsize=7)

    b = hist["burst_spikes_per_s"]
    ax[1, 0].plot(rests, b[:, 2], "o-", label="3rd stretch")
    ax[1, 0].axhline(b[0, 0], color="k", ls="--", lw=0.8, label="1st stretch")
    ax[1, 0].axhline(b[0, 1], color="r", ls=":", lw=0.8, label="2nd stretch")
    ax[1, 0].axvline(hist["bag_slack_after_second_s"], color="0.5", lw=0.8,
                     label="bag fibre slack ends")
    ax[1, 0].set(title=f"initial burst (peak Ia in first {BURST_WINDOW_S * 1e3:.0f} ms)",
                 xlabel="rest before 3rd stretch (s)", ylabel="burst (spikes/s)")
    ax[1, 0].legend(fontsize=7)
    vt = vel["traces"]
    vs = vel["velocities_nm_per_s"]
    for j, v in enumerate(vs):
        c = cmap(j / max(1, len(vs) - 1))
        ax[1, 1].plot(vt["time_s"], vt["ia_rate_spikes_per_s"][:, j], color=c, lw=0.8,
                      label=f"{v:g} nm/s")
    ax[1, 1].set(title="(b) ramp-hold stretches by 70.9 nm", xlabel="time (s)",
                 ylabel="Ia rate (spikes/s)", xlim=(0, min(vt["time_s"][-1], 3.5)))
    ax[1, 1].legend(fontsize=7)
    ax[1, 2].plot(vs, vel["dynamic_ia_spikes_per_s"], "o-", label="Ia, last 20 % of ramp")
    ax[1, 2].plot(vs, vel["peak_ia_spikes_per_s"], "s--", label="Ia, peak (initial burst)")
    ax[1, 2].plot(vs, vel["static_ia_spikes_per_s"], "^:", label="Ia, 0.5 s into hold")
    ax[1, 2].plot(vs, vel["dynamic_ii_spikes_per_s"], "d-.", label="II, last 20 % of ramp")
    ax[1, 2].set(xscale="log", title="firing vs stretch velocity",
                 xlabel="velocity (nm/s)", ylabel="rate (spikes/s)")
    ax[1, 2].xaxis.set_major_locator(matplotlib.ticker.FixedLocator(vs))
    ax[1, 2].xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax[1, 2].xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter([f"{v:g}" for v in vs]))
    ax[1, 2].legend(fontsize=7)
    ft = fus["traces"]
    colors = ("k", "tab:red", "tab:blue")
    for j, name in enumerate(fus["conditions"]):
        lab = {"none": "no drive", "gamma_dynamic": f"gamma dynamic {GAMMA_TEST:g}",
               "gamma_static": f"gamma static {GAMMA_TEST:g}"}.get(name, name)
        ax[1, 3].plot(ft["time_s"], ft["ia_rate_spikes_per_s"][:, j], color=colors[j % 3],
                      lw=0.9, label=f"Ia, {lab}")
        ax[1, 3].plot(ft["time_s"], ft["ii_rate_spikes_per_s"][:, j], color=colors[j % 3],
                      lw=0.8, ls="--", label=f"II, {lab}")
    ax[1, 3].set(title=f"(c) fusimotor drive, {VELOCITY_NM_PER_S:g} nm/s ramp-hold",
                 xlabel="time (s)", ylabel="rate (spikes/s)", xlim=(0, 1.6))
    ax[1, 3].legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _measures(res: dict[str, Any], keys: Sequence[str]) -> dict[str, Any]:
    return {k: res[k] for k in keys}


_VEL_KEYS = ("dynamic_ia_spikes_per_s", "peak_ia_spikes_per_s", "static_ia_spikes_per_s",
             "dynamic_index_ia_spikes_per_s", "dynamic_ii_spikes_per_s",
             "static_ii_spikes_per_s", "resting_ia_spikes_per_s", "resting_ii_spikes_per_s")


def run_spindle_experiment(out_dir: str | Path, quick: bool = False,
                           params: SpindleParams | None = None,
                           gamma_dynamic: float = 0.0, gamma_static: float = 0.0,
                           figure: bool = True, write_traces: bool = True) -> dict[str, Any]:
    """Run the three protocols and write the results into out_dir.

    Files: ``spindle_history.csv`` and ``spindle_velocity.csv`` (traces every 5 ms;
    skipped with ``write_traces=False``, ~1.8 MB for the full run),
    ``spindle_measures.csv`` (bursts and ramp responses), ``spindle_summary.json``
    and, with ``figure``, ``spindle.png``.

    Args:
        out_dir: output directory (created if missing).
        quick: 5 rest values and 3 velocities instead of 11 and 5 (the tests' form).
        params: spindle parameters (default ``SpindleParams()``).
        gamma_dynamic: gamma dynamic drive, fraction 0..1, held through protocols
            (a) and (b); protocol (c) sets its own drives.
        gamma_static: gamma static drive, fraction 0..1, as gamma_dynamic.
        figure: write ``spindle.png``.
        write_traces: write the two trace CSVs.

    Returns the summary dict (also the JSON file's content, which includes every
    parameter), with the figure's path under ``figure`` when one was written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = SpindleParams() if params is None else params
    rests = REST_S_QUICK if quick else REST_S_FULL
    vels = VELOCITIES_QUICK if quick else VELOCITIES_FULL
    hist = history_analysis(rests, params, gamma_dynamic, gamma_static)
    vel = velocity_analysis(vels, params, gamma_dynamic, gamma_static)
    fus = fusimotor_analysis(params)

    tr = hist["traces"]
    if write_traces:
        _write_traces(out, hist, vel)
    b = hist["burst_spikes_per_s"]
    late = hist["late_ramp_spikes_per_s"]
    rows = [["history", r, "rest_s", k + 1, float(b[j, k]), float(late[j, k])]
            for j, r in enumerate(hist["rest_s"]) for k in range(3)]
    rows += [["velocity", v, "velocity_nm_per_s", 1, float(vel["peak_ia_spikes_per_s"][j]),
              float(vel["dynamic_ia_spikes_per_s"][j])]
             for j, v in enumerate(vel["velocities_nm_per_s"])]
    _write_csv(out / "spindle_measures.csv",
               ["protocol", "value", "variable", "stretch", "burst_or_peak_ia_spikes_per_s",
                "late_ramp_ia_spikes_per_s"], rows)
    third = b[:, 2]
    first = float(b[0, 0])
    recovered = [r for r, x in zip(hist["rest_s"], third) if first > 0 and x >= 0.9 * first]
    rates = [x[k] for x in (tr, vel["traces"], fus["traces"])
             for k in ("ia_rate_spikes_per_s", "ii_rate_spikes_per_s")]
    summary: dict[str, Any] = {
        "experiment": "spindle", "quick": bool(quick), "dt_s": DT_S,
        "gamma_dynamic": gamma_dynamic, "gamma_static": gamma_static,
        "burst_window_s": BURST_WINDOW_S, "settle_s": SETTLE_S,
        "history": {
            "rest_s": hist["rest_s"],
            "burst_first_spikes_per_s": first,
            "burst_second_spikes_per_s": float(b[0, 1]),
            "burst_third_spikes_per_s": [float(x) for x in third],
            "third_over_first": [float(x / first) if first > 0 else None for x in third],
            "third_recovers_monotonically": bool(np.all(np.diff(third) >= -1e-9 * first)),
            "rest_s_to_90_percent": recovered[0] if recovered else None,
            "bag_slack_after_second_release_s": hist["bag_slack_after_second_s"],
            "burst_spikes_per_s": [[float(x) for x in row] for row in b],
            "late_ramp_ia_spikes_per_s": [[float(x) for x in row] for row in late],
            "ramp_peak_ia_spikes_per_s": [[float(x) for x in row]
                                          for row in hist["ramp_peak_spikes_per_s"]],
            "ramp_peak_time_s": [[float(x) for x in row] for row in hist["ramp_peak_time_s"]],
            "resting_ia_spikes_per_s": float(tr["resting_ia_spikes_per_s"][0]),
            "resting_ii_spikes_per_s": float(tr["resting_ii_spikes_per_s"][0]),
        },
        "velocity": {"velocities_nm_per_s": vel["velocities_nm_per_s"],
                     **_measures(vel, _VEL_KEYS)},
        "fusimotor": {"conditions": fus["conditions"], "gamma_dynamic": fus["gamma_dynamic"],
                      "gamma_static": fus["gamma_static"],
                      "velocity_nm_per_s": VELOCITY_NM_PER_S, **_measures(fus, _VEL_KEYS)},
        "all_finite_nonnegative": bool(all(np.all(np.isfinite(x)) and np.all(x >= 0)
                                           for x in rates)),
        "params": params.to_dict(),
    }
    (out / "spindle_summary.json").write_text(json.dumps(summary, indent=2))
    if figure:
        _figure(out / "spindle.png", hist, vel, fus)
        summary["figure"] = str(out / "spindle.png")
    return summary
