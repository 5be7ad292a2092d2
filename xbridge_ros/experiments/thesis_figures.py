"""The figures of the thesis's experiments, in the manner of its Figures 1 to 6 (ROS-free).

Each draws the :class:`~.protocol_run.Run` of a protocol (with its summary from
:mod:`.thesis_analyses`) into a PNG; :data:`PLOTS` maps a protocol's ``analysis`` key to
its figure, :func:`plot_generic` draws any other protocol. Matplotlib (Agg) is imported
when a figure is drawn.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..core.hill import HillMuscle
from .protocol_run import Run, sweep_array
from .thesis_analyses import L0_NM


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _kpa(x):
    return np.asarray(x) / 1e3


def plot_force_length(run: Run, path: Path) -> None:
    """Thesis Figs 1a and 2: imposed lengths, force traces, the XB and Hill curves."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    L = sweep_array(run, "length_nm")
    fa = sweep_array(run, "f_act")
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    full = np.flatnonzero(fa == 1.0)
    shown = full[np.unique(np.linspace(0, full.size - 1, 16).round().astype(int))]
    cmap = plt.get_cmap("viridis")
    for j, i in enumerate(shown):
        c = cmap(j / max(1, len(shown) - 1))
        ax[0, 0].plot(e.t, o["cmd_length"][:, i], color=c, lw=1)
        ax[0, 1].plot(e.t, _kpa(o["force"][:, i]), color=c, lw=1)
    ax[0, 0].set(title="a  imposed lengths (Fig. 1a), activation 1 from t = 0",
                 xlabel="time (s)", ylabel="command length (nm)")
    ax[0, 1].set(title="b  force during the holds (16 of the lengths)", xlabel="time (s)",
                 ylabel="force (kN m$^{-2}$)")
    hill = HillMuscle()
    xs = np.linspace(400, 2100, 500)
    for a, col in ((1.0, "k"), (0.5, "0.6")):
        s = fa == a
        order = np.argsort(L[s])
        ax[1, 0].plot(L[s][order], _kpa(run.readouts["force"][s][order]), color=col, lw=1.5,
                      label=f"activation {a:g}")
        ax[1, 1].plot(xs, _kpa(hill.force_length_curve(xs, a)), color=col, lw=1.5,
                      label=f"activation {a:g}")
    for a_ in ax[1]:
        a_.axvspan(1120, 1200, color="tab:green", alpha=0.12, lw=0)
        a_.axvline(L0_NM, color="tab:green", lw=0.6, ls=":")
        a_.set(xlabel="half-sarcomere length (nm)", ylabel="active force (kN m$^{-2}$)",
               xlim=(400, 2100))
        a_.legend(loc="upper right", fontsize=8)
    fl = run.summary.get("by_activation", {}).get("1", {})
    ax[1, 0].set_title("c  cross-bridge model (Fig. 2a)")
    if fl:
        ax[1, 0].text(0.02, 0.95, f"zero at {fl['last_zero_force_length_below_L0_nm']:.0f} and "
                      f"{fl['first_zero_force_length_above_L0_nm']:.0f} nm\nplateau "
                      f"{fl['plateau_nm'][0]:.0f}-{fl['plateau_nm'][1]:.0f} nm\nascending "
                      f"limb {100 * (fl['ascending_over_descending_slope'] - 1):.0f}% steeper",
                      transform=ax[1, 0].transAxes, va="top", fontsize=8)
    ax[1, 1].set_title("d  Hill-type model, De Groote et al. 2016 (Fig. 2b)")
    fig.suptitle("Force-length: isometric holds, activation 1 (black) and 0.5 (grey)")
    _save(fig, path)


def plot_force_velocity(run: Run, path: Path) -> None:
    """Thesis Figs 1b and 3: imposed lengths, traces, the XB and Hill curves."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    v = sweep_array(run, "v_L0_per_s")
    fa = sweep_array(run, "f_act")
    P = run.summary.get("passive_offset_N_per_m2", 0.0)
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    grid = np.flatnonzero((fa == 1.0) & (np.abs(v * 2 - np.round(v * 2)) < 1e-9)
                          & (np.abs(v) >= 1))
    grid = np.concatenate([grid, np.flatnonzero((fa == 1.0) & np.isin(np.round(v, 6),
                                                                      [0.0, 0.2, 0.3]))])
    cmap = plt.get_cmap("coolwarm")
    win = (e.t > -0.1) & (e.t < 0.15)
    for i in grid:
        c = cmap((v[i] + 8) / 16)
        ax[0, 0].plot(e.t[win] * 1e3, o["cmd_length"][win, i], color=c, lw=1)
        ax[0, 1].plot(e.t[win] * 1e3, _kpa(o["force_active"][win, i]), color=c, lw=1)
        ax[0, 2].plot(e.t[win] * 1e3, _kpa(o["force"][win, i]), color=c, lw=1)
    ax[0, 0].axhline(1392, color="0.5", lw=0.6, ls=":")
    ax[0, 0].set(title="a  imposed lengths (Fig. 1b); 1392 nm at t = 0",
                 xlabel="time (ms)", ylabel="command length (nm)")
    ax[0, 1].set(title="b  cross-bridge force (red: shortening)", xlabel="time (ms)",
                 ylabel="bridge force (kN m$^{-2}$)")
    ax[0, 2].set(title=f"c  total force = bridges + offset {P / 1e3:g} kN m$^{{-2}}$",
                 xlabel="time (ms)", ylabel="total force (kN m$^{-2}$)")
    for a_ in ax[0, 1:]:
        a_.axvline(0, color="0.5", lw=0.6, ls=":")
        a_.axhline(0, color="0.5", lw=0.6)
    hill = HillMuscle()
    vs = np.linspace(-10, 10, 401)
    for a, col in ((1.0, "k"), (0.5, "0.6")):
        s = fa == a
        order = np.argsort(v[s])
        for a_ in (ax[1, 0], ax[1, 1]):
            a_.plot(v[s][order], _kpa(run.readouts["force"][s][order]), "-o", ms=2.5,
                    color=col, lw=1.3, label=f"total, activation {a:g}")
            a_.plot(v[s][order], _kpa(run.readouts["force_active"][s][order]), "--",
                    color=col, lw=1, label=f"bridges, activation {a:g}")
        ax[1, 2].plot(vs, _kpa(hill.force_velocity_curve(vs, a, 1392.0)), color=col, lw=1.5,
                      label=f"activation {a:g}")
        vmax = run.summary.get("by_activation", {}).get(f"{a:g}", {}).get(
            "max_shortening_velocity_L0_per_s")
        if vmax is not None and math.isfinite(vmax):
            ax[1, 1].axvline(vmax, color=col, lw=0.8, ls=":")
            ax[1, 1].annotate(f"Vmax {vmax:.3f} L0/s", (vmax, 0), xytext=(4, 8 if a == 1 else
                                                                          22),
                              textcoords="offset points", fontsize=8, color=col)
    ax[1, 0].set(title="d  cross-bridge model, force at 1392 nm (Fig. 3a)",
                 xlabel="velocity (L0/s, + = shortening)", ylabel="force (kN m$^{-2}$)")
    ax[1, 1].set(title="e  the same, near zero velocity", xlim=(-1, 1),
                 xlabel="velocity (L0/s, + = shortening)", ylabel="force (kN m$^{-2}$)")
    ax[1, 2].set(title="f  Hill-type model at 1392 nm (Fig. 3b)",
                 xlabel="velocity (L0/s, + = shortening)", ylabel="active force (kN m$^{-2}$)")
    for a_ in ax[1]:
        a_.axhline(0, color="0.5", lw=0.6)
        a_.axvline(0, color="0.5", lw=0.6, ls=":")
        a_.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Force-velocity: 50 ms ramps through 1392 nm, with a constant passive offset "
                 f"of {P:.3g} N m$^{{-2}}$ (the thesis's \"constant passive force\"; without it "
                 f"fast shortening falls slack)", fontsize=10)
    _save(fig, path)


def plot_ramp_hold(run: Run, path: Path) -> None:
    """Thesis Fig. 4 (a, b or c, d): imposed lengths and bridge force."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    fixed_length = run.spec.name == "ramp_hold_length"
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("viridis")
    win = e.t > -0.5
    vel = run.summary.get("velocity_nm_per_s", [math.nan] * e.n_variants)
    for i in range(e.n_variants):
        c = cmap(i / max(1, e.n_variants - 1))
        lab = (f"{vel[i]:.1f} nm/s" if fixed_length
               else f"to {run.readouts['end_length'][i]:.0f} nm")
        ax[0].plot(e.t[win], o["cmd_length"][win, i], color=c, lw=1, label=lab)
        ax[1].plot(e.t[win], _kpa(o["force_active"][win, i]), color=c, lw=1)
    panels = ("c", "d") if fixed_length else ("a", "b")
    ax[0].set(title=f"{panels[0]}  imposed lengths (Fig. 4{panels[0]})", xlabel="time (s)",
              ylabel="command length (nm)")
    ax[1].set(title=f"{panels[1]}  cross-bridge force (Fig. 4{panels[1]})", xlabel="time (s)",
              ylabel="bridge force (kN m$^{-2}$)")
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(run.spec.title + "; activation 1, t = 0 at the start of the stretch",
                 fontsize=10)
    _save(fig, path)


def plot_small_steps(run: Run, path: Path) -> None:
    """Thesis Fig. 5: imposed lengths, bridge force, bound fraction."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    d = sweep_array(run, "step_nm")
    P = run.summary.get("passive_offset_N_per_m2", 0.0)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    cmap = plt.get_cmap("plasma")
    win = (e.t > -0.01) & (e.t < 0.3)
    for i in range(e.n_variants):
        c = cmap(0.85 * i / max(1, e.n_variants - 1))
        ax[0].plot(e.t[win] * 1e3, o["cmd_length"][win, i], color=c, lw=1,
                   label=f"{d[i]:.2f} nm")
        ax[1].plot(e.t[win] * 1e3, _kpa(o["force_active"][win, i]), color=c, lw=1)
        ax[2].plot(e.t[win] * 1e3, o["f_bound"][win, i], color=c, lw=1)
    ax[0].set(title="a  imposed lengths (Fig. 5a)", xlabel="time (ms)",
              ylabel="command length (nm)")
    ax[1].axhline(0, color="0.5", lw=0.6)
    ax[1].set(title="b  cross-bridge force (Fig. 5b)", xlabel="time (ms)",
              ylabel="bridge force (kN m$^{-2}$)")
    ax[2].set(title="c  bound fraction: unchanged within the 1 ms step", xlabel="time (ms)",
              ylabel="f_bound")
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"Small steps at L0, activation 1, with a constant passive offset of {P:.3g} "
                 f"N m$^{{-2}}$ so that negative bridge force does not make the "
                 f"half-sarcomere slack", fontsize=10)
    _save(fig, path)


def plot_history(run: Run, path: Path) -> None:
    """Thesis Fig. 6: imposed lengths and bridge force coloured by rest time."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    rest = sweep_array(run, "rest_s")
    fig = plt.figure(figsize=(11, 10))
    gs = fig.add_gridspec(3, 2)
    ax = [fig.add_subplot(gs[0, :])]
    ax.append(fig.add_subplot(gs[1, :], sharex=ax[0]))
    ax_first = fig.add_subplot(gs[2, 0])
    ax_third = fig.add_subplot(gs[2, 1], sharey=ax_first)
    cmap = plt.get_cmap("viridis")
    win = e.t > -0.3
    order = np.argsort(rest)
    for seg, style in (("stretch1", "-"), ("stretch2", "--")):
        sp = e.span(order[-1], seg)
        tt = (np.arange(sp.start - 1, sp.stop + 600) - sp.start + 1) * e.dt_s
        ax_first.plot(tt, _kpa(o["force_active"][sp.start - 1:sp.stop + 600, order[-1]]),
                      "k", ls=style, lw=1.2, label=f"{seg[:-1]} {seg[-1]}")
    for j, i in enumerate(order):
        c = "k" if j == len(order) - 1 else cmap(j / max(1, len(order) - 1))
        sp = e.span(i, "stretch3")
        tt = (np.arange(sp.start - 1, sp.stop + 600) - sp.start + 1) * e.dt_s
        ax_third.plot(tt, _kpa(o["force_active"][sp.start - 1:sp.stop + 600, i]), color=c,
                      lw=1.1, label=f"rest {rest[i]:g} s")
    ax_first.set(title="c  first (short-range-stiffness peak) and second stretch",
                 xlabel="time (s) from the stretch's start", ylabel="bridge force (kN m$^{-2}$)")
    ax_third.set(title="d  third stretch after each rest: the peak returns with rest",
                 xlabel="time (s) from the stretch's start")
    ax_first.legend(fontsize=7)
    ax_third.legend(fontsize=7, ncol=2)
    for j, i in enumerate(order):
        last = j == len(order) - 1
        c = "k" if last else cmap(j / max(1, len(order) - 1))
        ax[0].plot(e.t[win], o["cmd_length"][win, i], color=c, lw=1.2 if last else 0.9,
                   label=f"rest {rest[i]:g} s")
        ax[1].plot(e.t[win], _kpa(o["force_active"][win, i]), color=c,
                   lw=1.2 if last else 0.9)
    ax[0].set(title="a  imposed lengths (Fig. 6a)", ylabel="command length (nm)")
    ax[1].set(title="b  cross-bridge force (Fig. 6b); the longest rest in black",
              xlabel="time (s) from the first stretch", ylabel="bridge force (kN m$^{-2}$)")
    ax[0].legend(fontsize=7, ncol=6, loc="upper right")
    fig.suptitle("History: ramp-releases at 118.2 nm/s from 1130 nm, rest before the third",
                 fontsize=10)
    _save(fig, path)


def plot_generic(run: Run, path: Path) -> None:
    """Lengths, force and bound fraction of every variant (protocols without an analysis)."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i in range(min(e.n_variants, 12)):
        ax[0].plot(e.t, o["cmd_length"][:, i], lw=1, label=f"command {e.labels[i]}")
        ax[0].plot(e.t, o["hs_length"][:, i], lw=1, ls="--", label="half-sarcomere")
        ax[1].plot(e.t, _kpa(o["force"][:, i]), lw=1)
        ax[2].plot(e.t, o["f_bound"][:, i], lw=1, label="f_bound")
        ax[2].plot(e.t, o["f_act"][:, i], lw=1, ls=":", label="f_act")
    ax[0].set(ylabel="length (nm)", title=run.spec.title)
    ax[0].legend(fontsize=7)
    ax[1].set(ylabel="force (kN m$^{-2}$)")
    ax[2].set(ylabel="fraction", xlabel="time (s)")
    ax[2].legend(fontsize=7)
    _save(fig, path)


PLOTS: dict[str, Callable[[Run, Path], None]] = {
    "force_length": plot_force_length,
    "force_velocity": plot_force_velocity,
    "ramp_hold": plot_ramp_hold,
    "small_steps": plot_small_steps,
    "history": plot_history,
}


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)
