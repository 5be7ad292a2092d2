"""Outputs of a fit: params YAML, report JSON, a PNG of data vs fit, progress lines.

``NAME_params.yaml`` holds every field of the fitted :class:`HalfSarcomereParams` under a
``params:`` key, loadable by ``HalfSarcomereParams.from_yaml`` (so by ``xbridge simulate
--params`` and muscle_node's ``params_file``). ``NAME_report.json`` holds the fitted
values, their uncertainty, the residuals per target, the stages' outcomes and wall
times. ``NAME_fit.png`` plots each target's data with the model's values.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np


class ProgressPrinter:
    """Prints progress lines to a stream, at most one per ``every_s`` (the last always)."""

    def __init__(self, stream: TextIO | None = None, every_s: float = 2.0,
                 enabled: bool = True) -> None:
        self.stream = stream or sys.stderr
        self.every_s = every_s
        self.enabled = enabled
        self._last = -math.inf

    def __call__(self, line: str, force: bool = False) -> None:
        now = time.monotonic()
        if self.enabled and (force or now - self._last >= self.every_s):
            self._last = now
            self.stream.write(line + "\n")
            self.stream.flush()


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_params_yaml(path: Path, params: Any, header: str) -> None:
    """The fitted parameter set as YAML (``params:`` mapping), with a comment header."""
    import yaml

    body = yaml.safe_dump({"params": params.to_dict()}, sort_keys=False)
    lines = "".join(f"# {h}\n" for h in header.splitlines())
    path.write_text(lines + body)


def write_report_json(path: Path, report: dict[str, Any]) -> None:
    """The report as JSON (non-finite numbers as null)."""
    path.write_text(json.dumps(_clean(report), indent=2) + "\n")


def plot_fit(path: Path, targets: list[Any], model: list[np.ndarray], title: str) -> None:
    """One panel per target: data (markers) and model at the fitted parameters (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(targets)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.4), squeeze=False)
    for ax, t, m in zip(axes[0], targets, model):
        order = np.argsort(t.x) if t.kind in ("force_length", "force_velocity") else \
            np.arange(t.x.size)
        series = t.kind in ("timeseries", "recording")
        ax.plot(t.x[order], t.data[order], "-" if series else "o", color="0.3",
                ms=4, lw=1.0, label="data")
        ax.plot(t.x[order], m[order], "-", color="C3", lw=1.4, label="model")
        ax.set_xlabel(t.x_label)
        ax.set_ylabel(t.y_label)
        ax.set_title(f"{t.name} ({t.kind})", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
