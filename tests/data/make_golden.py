"""Write golden_model.npz: reference outputs of the numpy model on the test protocols.

Generated once, from the numpy implementation as it stood before the compiled
backend (issue #7), and kept so that tests/test_kernels.py can hold every
backend's outputs equal to rounding against it. Each protocol stores its inputs
(parameter sets as JSON, dt, activation and command per step, initial lengths)
and its outputs, so the test replays it without this script. Run it again only
if the physics changes on purpose:

    python tests/data/make_golden.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from xbridge_ros.core.model import HalfSarcomereBatch
from xbridge_ros.core.params import HalfSarcomereParams, preset

OUT = Path(__file__).with_name("golden_model.npz")
COLUMNS = ("force", "force_active", "force_passive", "f_bound", "f_overlap", "hs_length",
           "slack")
L0 = 1160.0


def _hold(L, T):
    return np.full(T, float(L))


def protocols():
    """name -> (params list, dt, f_act (T, N), cmd (T, N), initial length (N,))."""
    # the model the golden file records predates MODEL_SPEC's slack force tolerance and
    # unloaded rule: its params (stored without those keys) have them off
    off = HalfSarcomereParams.slack_rules_off()
    thesis = preset("thesis").replace(**off)
    passive = preset("thesis_passive").replace(**off)
    offset = thesis.replace(passive_offset_N_per_m2=2.0e4)
    expo = thesis.replace(passive_mode="exponential", passive_offset_N_per_m2=1.0e3)
    gq = preset("gaussian_quartic").replace(**off)
    stiff = thesis.replace(compliance_factor=0.8, x_ps_nm=4.0)
    out = {}

    # isometric holds at several lengths, activation 1 -> 0.5 -> 0
    lengths = np.array([600.0, 900.0, 1160.0, 1400.0, 1800.0, 1950.0])
    fa = np.concatenate([np.full(300, 1.0), np.full(200, 0.5), np.full(100, 0.0)])
    out["isometric"] = ([thesis] * lengths.size, 1e-3, np.repeat(fa[:, None], lengths.size, 1),
                        np.repeat(lengths[None, :], fa.size, 0), lengths)

    # small steps: shorten by 1..5 nm within 1 ms after settling
    steps = np.arange(1.0, 6.0)
    cmd = np.full((500, steps.size), L0)
    cmd[300:] -= steps[None, :]
    out["small_steps"] = ([thesis] * steps.size, 1e-3, np.ones_like(cmd), cmd,
                          np.full(steps.size, L0))

    # stretches: constant-velocity ramp-hold and fixed end length at 200 nm/s
    T = 900
    t = np.arange(1, T + 1) * 1e-3
    ramp1 = L0 + 100.0 * np.clip(t - 0.2, 0, 0.4)
    ramp2 = np.minimum(L0 + 200.0 * np.clip(t - 0.2, 0, None), 1360.0)
    cmd = np.stack([ramp1, ramp2], axis=1)
    out["stretch"] = ([thesis, passive], 1e-3, np.ones_like(cmd), cmd, np.full(2, L0))

    # fast shortening into slack at 2, 4, 8 L0/s, with and without passive / offset
    cells, cmds = [], []
    for p in (thesis, passive, offset, expo):
        for v in (2.0, 4.0, 8.0):
            L = np.full(700, 1392.0)
            k = np.arange(300, 350)
            L[300:350] = 1392.0 - v * L0 * 1e-3 * (k - 299)
            L[350:500] = L[349]
            L[500:] = np.minimum(L[349] + 500.0 * 1e-3 * np.arange(1, 201), 1392.0)
            cells.append(p)
            cmds.append(L)
    cmd = np.stack(cmds, axis=1)
    out["fast_shortening"] = (cells, 1e-3, np.ones_like(cmd), cmd, np.full(len(cells), 1392.0))

    # below the minimum length, releases at rest, activation on while slack
    L = np.concatenate([_hold(1000, 100), np.linspace(1000, 700, 30), _hold(700, 100),
                        np.linspace(700, 1160, 100), _hold(1160, 100)])
    fa = np.concatenate([np.zeros(50), np.ones(L.size - 50)])
    fa2 = np.concatenate([np.ones(120), np.zeros(100), np.ones(L.size - 220)])
    out["min_length"] = ([thesis, passive], 1e-3, np.stack([fa, fa2], 1),
                         np.stack([L, L], 1), np.full(2, 1000.0))

    # history: three ramp-release cycles at 118.2 nm/s from 1130 nm, rest 0.5 s before the third
    dt = 1e-3
    up = 1130.0 + 118.2 * dt * np.arange(1, 601)
    cyc = np.concatenate([up, up[::-1] - 118.2 * dt])
    L = np.concatenate([_hold(1130, 300), cyc, cyc, _hold(1130, 500), cyc, _hold(1130, 100)])
    out["history"] = ([thesis], dt, np.ones((L.size, 1)), L[:, None], np.array([1130.0]))

    # different parameters per cell, random-walk commands, varying activation, dt 0.5 ms
    rng = np.random.default_rng(7)
    cells = [thesis, passive, offset, expo, gq, stiff]
    T = 800
    cmd = 1160.0 + np.cumsum(rng.normal(0.0, 4.0, (T, len(cells))), axis=0)
    cmd[400:420] -= np.linspace(0, 80, 20)[:, None]
    fa = np.clip(0.5 + np.cumsum(rng.normal(0.0, 0.05, (T, len(cells))), axis=0), 0, 1)
    out["mixed_random"] = (cells, 5e-4, fa, cmd, np.full(len(cells), 1160.0))
    return out


def run(params, dt, fa, cmd, L_init):
    b = HalfSarcomereBatch(list(params), initial_length_nm=L_init, backend="numpy") \
        if "backend" in HalfSarcomereBatch.__init__.__code__.co_varnames \
        else HalfSarcomereBatch(list(params), initial_length_nm=L_init)
    res = {c: np.empty(fa.shape, dtype=bool if c == "slack" else np.float64) for c in COLUMNS}
    for k in range(fa.shape[0]):
        r = b.step(dt, fa[k], cmd[k])
        for c in COLUMNS:
            res[c][k] = getattr(r, c)
    res["n_final"] = b.bound_distribution
    return res


def main() -> None:
    data = {}
    for name, (params, dt, fa, cmd, L_init) in protocols().items():
        data[f"{name}/params"] = np.array([json.dumps(p.to_dict()) for p in params])
        data[f"{name}/dt"] = np.array(dt)
        data[f"{name}/f_act"] = fa
        data[f"{name}/cmd"] = cmd
        data[f"{name}/initial_length"] = np.asarray(L_init, dtype=np.float64)
        for key, v in run(params, dt, fa, cmd, L_init).items():
            data[f"{name}/{key}"] = v
    np.savez_compressed(OUT, **data)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    HalfSarcomereParams()  # the default set must build
    main()
