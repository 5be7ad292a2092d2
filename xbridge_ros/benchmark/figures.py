"""Figures of a benchmark run (matplotlib with the Agg backend): each experiment module's
data against every model."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_figures(summary: dict, out: Path) -> dict:
    """Write the figures of every experiment present; returns {name: path}."""
    files = {}
    exps = summary["experiments"]
    if "kirsch1994" in exps:
        files.update(kirsch_figures(exps["kirsch1994"]["models"], out))
    for name, fn in (("herzog_leonard2002", "herzog_leonard_figure"),
                     ("force_velocity", "guard_figure"), ("force_length", "guard_figure"),
                     ("short_range_stiffness", "short_range_figure"),
                     ("leonard2010", "leonard2010_figure")):
        if name in exps:
            f = globals().get(fn)
            if f is not None:
                files.update(f(name, exps[name]["models"], out))
    return files


def kirsch_figures(results: dict, out: Path) -> dict:
    plt = _plt()
    first = next(iter(results.values()))
    lines = first["data_lines"]
    cells = sorted({(c["amplitude_mm"], c["bandwidth_hz"]) for c in first["cells"]})
    files = {}
    for key, unit in (("K", "N/mm"), ("B", "N s/mm")):
        fig, axes = plt.subplots(3, 3, figsize=(11, 9), squeeze=False)
        for i, A in enumerate((0.4, 0.8, 1.6)):
            for j, bw in enumerate((15.0, 35.0, 90.0)):
                ax = axes[i][j]
                ax.set_title(f"{A} mm, {bw:g} Hz", fontsize=9)
                d = lines.get(f"{A}mm_{bw:g}Hz", {}).get(key)
                F = np.linspace(0, 12, 2)
                if d:
                    y = d["slope"] * F + d["intercept"]
                    ax.plot(F, y, "k-", lw=1.5, label="Kirsch 1994")
                    ax.fill_between(F, y - d["residual_sd"], y + d["residual_sd"],
                                    color="0.85")
                for name, r in results.items():
                    cs = [c for c in r["cells"] if (c["amplitude_mm"], c["bandwidth_hz"])
                          == (A, bw)]
                    if cs:
                        ax.plot([c["force_N"] for c in cs],
                                [c[f"{key}_N_per_mm" if key == "K" else "B_N_s_per_mm"]
                                 for c in cs], "o-", ms=4, label=name)
                if (A, bw) not in cells:
                    ax.text(0.5, 0.5, "not run", transform=ax.transAxes, ha="center")
                ax.set_xlabel("mean force (N)", fontsize=8)
                ax.set_ylabel(f"{key} ({unit})", fontsize=8)
                ax.tick_params(labelsize=7)
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"Kirsch 1994: {'stiffness' if key == 'K' else 'damping'} against "
                     "force (line: data fit, band: its residual SD)")
        fig.tight_layout()
        p = out / f"kirsch1994_{key}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        files[f"kirsch1994_{key}"] = str(p)
    from .kirsch import FIG3_FORCE_N, fig3_data

    data = fig3_data()
    fig, axes = plt.subplots(3, 2, figsize=(10, 9), squeeze=False)
    for j, bw in enumerate((15.0, 90.0)):
        for i, panel in enumerate(("gain", "phase", "coherence")):
            ax = axes[i][j]
            f, v = data[(panel, bw)]
            ax.plot(f, v, "k.", label="Kirsch 1994 Fig 3")
            for name, r in results.items():
                spec = r.get("_spectra", {}).get((1.6, bw, FIG3_FORCE_N))
                if spec is None:
                    continue
                fr, H, coh, _ = spec
                m = fr <= 1.2 * bw
                y = {"gain": np.abs(H[m]), "phase": np.degrees(np.angle(H[m])),
                     "coherence": coh[m]}[panel]
                ax.plot(fr[m], y, "-", lw=1, label=name)
            ax.set_title(f"1.6 mm, {bw:g} Hz: {panel}", fontsize=9)
            ax.set_xlabel("frequency (Hz)", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    p = out / "kirsch1994_fig3.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    files["kirsch1994_fig3"] = str(p)
    return files
