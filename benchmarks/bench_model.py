"""Benchmark of the half-sarcomere model core (a script, not a test; issues #3 and #7).

Prints, as markdown tables, medians over repeated runs in this one process:

* one half-sarcomere, default grid (thesis preset, 81 bins, dt = 1 ms), three
  protocols (isometric hold and a +-2 nm 5 Hz sinusoid: never slack; fast
  releases at 8 L0/s and back: mostly slack), in microseconds per step for ``step()`` (one
  Python call per step, loop included) and for ``run()`` (whole protocol per call),
  for both backends (numpy, numba) and for the baseline;
* the baseline: a straightforward per-step general-ODE implementation of the same
  equations (:class:`SolveIvpHalfSarcomere` below, not part of the package):
  ``scipy.integrate.solve_ivp`` (RK23, MATLAB's ode23 method) integrates
  dn/dt = f A - g n over each dt, then the distribution is shifted, and slack uses a
  bracketed ``brentq`` root search every step. Its deviation from the model is
  printed (it should agree to the ODE tolerance);
* speed-up ratios: baseline / numpy, baseline / numba, numpy / numba;
* batches of 1, 10, 100 and 1000 cells with and without slack-prone protocols:
  half-sarcomere-steps per second (cells x steps / wall time), ``run()`` and
  (numba) the batch ``step()`` per call, one thread.

Targets (issue #7): <= 3 us per step single, with and without slack; >= 1e6
half-sarcomere-steps/s at 1000 cells on one core.

Usage: ``source scripts/env.sh; python benchmarks/bench_model.py [--quick]``
(``--quick``: fewer steps and repeats, about a minute; the full run takes a few).

Before/after on a shared machine: ``--against REV`` (a git revision, or a directory
holding ``xbridge_ros/core``) loads that tree's core beside this one, as a package of
its own, and times both in the same process, interleaved round by round, in CPU time
(``time.process_time``): other jobs on the machine then slow both alike, which
separate runs of this script under a changing load do not.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from xbridge_ros.core.model import (  # noqa: E402
    HalfSarcomere,
    HalfSarcomereBatch,
    numba_available,
)
from xbridge_ros.core.params import HalfSarcomereParams, preset  # noqa: E402
from xbridge_ros.core.rates import rates_per_s, strain_grid_nm  # noqa: E402

DT = 1e-3  # s
L0 = 1160.0  # nm
L_RELEASE = 1392.0  # nm, where the force-velocity ramps of the thesis cross
CYCLE = 60  # steps of one release cycle


# ----------------------------------------------------------------- baseline
class SolveIvpHalfSarcomere:
    """The MODEL_SPEC half-sarcomere stepped with a general ODE solver (the baseline).

    Same equations and step order as the model, written plainly: per step, A is
    fixed, ``solve_ivp`` integrates dn/dt = f A - g n over dt (RK23, rtol 1e-6,
    atol 1e-10), the distribution is shifted by compliance * dL with linear
    interpolation (zero outside the grid), and the slack test searches L_zero with
    ``brentq`` (xtol 1e-10 nm) inside a bracket stepped one bin-shift at a time.

    Args:
        params: parameter set.
        length_nm: initial half-sarcomere length, nm.
    """

    def __init__(self, params: HalfSarcomereParams, length_nm: float) -> None:
        self.p = params
        self.x = strain_grid_nm(params)
        self.f, self.g = rates_per_s(params)
        self.K = params.force_per_nm_N_per_m2
        self.c = params.compliance_factor
        self.dx = params.dx_nm
        self.xp = np.concatenate([[self.x[0] - self.dx], self.x, [self.x[-1] + self.dx]])
        self.n = np.zeros(self.x.size)
        self.L = float(length_nm)

    def overlap(self, L: float) -> float:
        """f_overlap at L (nm)."""
        p = self.p
        if L >= p.thin_filament_nm:
            return min(1.0, max(0.0, (p.thin_filament_nm + p.thick_filament_nm - L)
                                / (p.thick_filament_nm - p.bare_zone_nm)))
        return max(0.0, 1.0 + p.overlap_falloff_per_nm * (L - p.thin_filament_nm))

    def passive(self, L: float) -> float:
        """Passive force at L (nm), N m^-2."""
        p = self.p
        out = p.passive_offset_N_per_m2
        if p.passive_mode == "linear":
            out += p.k_passive_N_per_m2_per_nm * (L - p.passive_slack_length_nm)
        elif p.passive_mode == "exponential":
            out += p.passive_sigma_N_per_m2 * math.expm1(
                (L - p.passive_slack_length_nm) / p.passive_length_scale_nm)
        return out

    def shifted(self, n: np.ndarray, dL: float) -> np.ndarray:
        """n moved by a length change dL (nm): n_new(x) = n(x - c dL)."""
        if dL == 0.0:
            return n
        return np.interp(self.x - self.c * dL, self.xp, np.concatenate([[0.0], n, [0.0]]))

    def force(self, n: np.ndarray, L: float) -> float:
        """Total force, N m^-2."""
        return self.K * float(np.dot(self.x + self.p.x_ps_nm, n)) + self.passive(L)

    def kinetics(self, n: np.ndarray, A: float) -> np.ndarray:
        """n after dt of dn/dt = f A - g n, by solve_ivp."""
        f, g = self.f, self.g
        sol = solve_ivp(lambda t, y: f * A - g * y, (0.0, DT), n, method="RK23",
                        rtol=1e-6, atol=1e-10)
        return np.maximum(sol.y[:, -1], 0.0)

    def zero_shift(self, n: np.ndarray, L: float, s_limit: float) -> float | None:
        """The length change s (nm) nearest 0 at which the force is zero, or None."""
        F = lambda s: self.force(self.shifted(n, s), L + s)  # noqa: E731
        F0 = F(0.0)
        if F0 == 0.0:
            return 0.0
        h = self.dx / self.c
        direction = -1.0 if F0 > 0 else 1.0
        prev = 0.0
        for m in range(1, 100000):
            s = direction * m * h
            if direction < 0 and s <= s_limit:
                s = s_limit
            if (F(s) > 0) != (F0 > 0) or F(s) == 0.0:
                return brentq(F, min(prev, s), max(prev, s), xtol=1e-10)
            if direction < 0 and s == s_limit:
                return None
            prev = s
        raise RuntimeError("no zero-force length")

    def step(self, f_act: float, cmd: float) -> tuple[float, float, bool]:
        """One step of dt: (total force N m^-2, hs_length nm, slack)."""
        p = self.p
        target = max(cmd, p.min_length_nm)
        n, L = self.n, self.L
        s0 = self.zero_shift(n, L, target - L)
        if s0 is not None and L + s0 > target:  # slack
            L1 = L + s0
            n1 = self.shifted(n, s0)
            A = max(0.0, min(f_act, f_act * self.overlap(L1)) - n1.sum())
            n2 = self.kinetics(n1, A)
            s1 = self.zero_shift(n2, L1, target - L1)
            L_new = target if s1 is None else max(L1 + s1, target)
            self.n = self.shifted(n2, L_new - L1)
            self.L = L_new
        else:
            A = max(0.0, min(f_act, f_act * self.overlap(target)) - n.sum())
            self.n = self.shifted(self.kinetics(n, A), target - L)
            self.L = target
        return self.force(self.n, self.L), self.L, self.L != cmd


# ---------------------------------------------------------------- protocols
def single_protocols(T: int) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """name -> (settling length nm, f_act (T,), cmd (T,) nm), dt = DT."""
    k = np.arange(T)
    sine = L0 + 2.0 * np.sin(2.0 * np.pi * 5.0 * DT * k)  # +-2 nm at 5 Hz: never slack
    phase = k % CYCLE
    release = np.where(phase < CYCLE // 2,
                       L_RELEASE - 8.0 * L0 * DT * (phase + 1),  # 8 L0/s shortening
                       L_RELEASE - 8.0 * L0 * DT * (CYCLE - phase - 1))  # and back
    return {
        "isometric": (L0, np.ones(T), np.full(T, L0)),
        "sinusoid 2 nm 5 Hz": (L0, np.ones(T), sine),
        "fast release (slack)": (L_RELEASE, np.ones(T), release),
    }


def batch_protocol(N: int, T: int, slack: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(initial length (N,), f_act (T, N), cmd (T, N)) with per-cell phases."""
    rng = np.random.default_rng(N)
    k = np.arange(T)[:, None] + rng.integers(0, 200, N)[None, :]
    fa = np.broadcast_to(rng.uniform(0.3, 1.0, N), (T, N))
    if not slack:
        base = rng.uniform(1000.0, 1500.0, N)
        cmd = base + 2.0 * np.sin(2.0 * np.pi * 5.0 * DT * k)
        return base, fa, cmd
    phase = k % CYCLE
    cmd = np.where(phase < CYCLE // 2, L_RELEASE - 8.0 * L0 * DT * (phase + 1),
                   L_RELEASE - 8.0 * L0 * DT * (CYCLE - phase - 1))
    return np.full(N, L_RELEASE), fa, cmd


# ------------------------------------------------------------------- timing
def median_time(fn, repeats: int, setup=None) -> float:
    """Median wall time of fn() over repeats (setup() before each, not timed), s."""
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def settled(hs, L: float, steps: int = 500):
    """Bring a model to steady isometric contraction at L (nm), activation 1."""
    hs.reset(L)
    hs.run(DT, np.ones(steps), np.full(steps, L))
    return hs.get_state()


def bench_single(backends, T_fast: int, T_numpy: int, T_base: int, repeats: int):
    """Rows: (protocol, slack %, {column: us per step}); plus baseline deviations."""
    rows, devs = [], {}
    for name, (L_set, fa, cmd) in single_protocols(max(T_fast, T_numpy, T_base)).items():
        res = {}
        slack_pct = None
        for be in backends:
            hs = HalfSarcomere(backend=be)
            st = settled(hs, L_set)
            T = T_fast if be == "numba" else T_numpy
            fa_l, cmd_l = [float(v) for v in fa[:T]], [float(v) for v in cmd[:T]]
            hs.step(DT, 1.0, L_set)  # the first step with a dt builds its constants

            def by_step(hs=hs, fa_l=fa_l, cmd_l=cmd_l):
                step = hs.step
                for a, c in zip(fa_l, cmd_l):
                    step(DT, a, c)

            t = median_time(by_step, repeats, lambda hs=hs, st=st: hs.set_state(st))
            res[f"{be} step()"] = t / T * 1e6
            t = median_time(lambda hs=hs, T=T, fa=fa, cmd=cmd: hs.run(DT, fa[:T], cmd[:T]),
                            repeats,
                            lambda hs=hs, st=st: hs.set_state(st))
            res[f"{be} run()"] = t / T * 1e6
            hs.set_state(st)
            out = hs.run(DT, fa[:T], cmd[:T])
            slack_pct = 100.0 * float(np.mean(out["slack"]))
        # baseline, from the same settled state
        ref = HalfSarcomere(backend=backends[-1])
        st = settled(ref, L_set)
        model_out = ref.run(DT, fa[:T_base], cmd[:T_base])
        base = SolveIvpHalfSarcomere(preset("thesis"), L_set)

        def base_run(base=base, st=st, fa=fa, cmd=cmd):
            base.n = st["n"][0].copy()
            base.L = float(st["hs_length_nm"][0])
            return [base.step(a, c) for a, c in zip(fa[:T_base], cmd[:T_base])]

        times, outs = [], None
        for _ in range(max(1, repeats // 2)):
            t0 = time.perf_counter()
            outs = base_run()
            times.append(time.perf_counter() - t0)
        res["solve_ivp baseline"] = statistics.median(times) / T_base * 1e6
        F = np.array([o[0] for o in outs])
        L = np.array([o[1] for o in outs])
        devs[name] = (float(np.max(np.abs(F - model_out["force"]))) / 1.62e5,
                      float(np.max(np.abs(L - model_out["hs_length"]))),
                      int(np.sum(np.array([o[2] for o in outs]) != model_out["slack"])))
        rows.append((name, slack_pct, res))
    return rows, devs


def bench_batches(backends, sizes, cell_steps: dict, repeats: int):
    """Rows: (N, slack-prone, slack %, {column: hs-steps per s})."""
    rows = []
    for slack in (False, True):
        for N in sizes:
            res, slack_pct = {}, None
            for be in backends:
                budget = cell_steps[(be, slack)]
                T = max(2, min(2000, budget // N))
                L_init, fa, cmd = batch_protocol(N, T + 300, slack)
                b = HalfSarcomereBatch(preset("thesis"), N, initial_length_nm=L_init,
                                       backend=be)
                warm = 300 if be == "numba" or N * 300 < 20000 else 3
                b.run(DT, fa[:warm], cmd[:warm])  # settle (and compile)
                st = b.get_state()
                fa_t, cmd_t = fa[300:300 + T], cmd[300:300 + T]
                t = median_time(lambda b=b, fa_t=fa_t, cmd_t=cmd_t: b.run(DT, fa_t, cmd_t),
                                repeats, lambda b=b, st=st: b.set_state(st))
                res[f"{be} run()"] = N * T / t
                if be == "numba":
                    def by_step(b=b, fa_t=fa_t, cmd_t=cmd_t):
                        for k in range(fa_t.shape[0]):
                            b.step(DT, fa_t[k], cmd_t[k])
                    t = median_time(by_step, repeats, lambda b=b, st=st: b.set_state(st))
                    res[f"{be} step()"] = N * T / t
                b.set_state(st)
                slack_pct = 100.0 * float(np.mean(b.run(DT, fa_t, cmd_t)["slack"]))
            rows.append((N, slack, slack_pct, res))
    return rows


def fmt(v: float) -> str:
    """A number for the tables: 3 significant digits, engineering style for big ones."""
    if v >= 1e5:
        return f"{v:.2e}"
    if v >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}"


# ----------------------------------------------------- before/after, one process
def load_core_from(rev_or_dir: str):
    """The ``model`` module of another tree's xbridge_ros/core, imported as a package of
    its own (a temporary copy: its numba cache stays there)."""
    import importlib
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    tmp = Path(tempfile.mkdtemp(prefix="bench_model_against_"))
    src = Path(rev_or_dir)
    if (src / "xbridge_ros" / "core").is_dir():
        shutil.copytree(src / "xbridge_ros" / "core", tmp / "against_core")
    else:
        root = Path(__file__).resolve().parents[1]
        archive = subprocess.run(["git", "-C", str(root), "archive", rev_or_dir,
                                  "xbridge_ros/core"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
        (tmp / "xbridge_ros" / "core").rename(tmp / "against_core")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("against_core.model")


def extensions_on(mod):
    """The thesis preset of a core module with every extension of docs/model.md on (the OFF
    state with stretch-side parking, active titin; None where the module has none)."""
    p = mod.preset("thesis")
    if not hasattr(p, "off_state"):
        return None
    return p.replace(off_state=True, k_to_off_per_s=0.024, k_to_on_per_s=0.62,
                     off_k_force=0.38, off_park_fraction=0.76, off_park_x_nm=1.0,
                     titin_k_active_N_per_m2_per_nm=200.0, titin_tau_active_s=5.0)


def bench_against(other, rounds: int) -> None:
    """Print CPU microseconds per half-sarcomere-step, this tree against another, and this
    tree with every extension on (docs/model.md; the issue-24 goal: within 1.5x)."""
    import xbridge_ros.core.model as this

    T = 1000
    k = np.arange(T)
    cases = {
        "numba step() isometric": ("step", "numba", L0, np.full(T, L0)),
        "numba step() sinusoid": ("step", "numba", L0,
                                  single_protocols(T)["sinusoid 2 nm 5 Hz"][2]),
        "numba step() release": ("step", "numba", L_RELEASE,
                                 single_protocols(T)["fast release (slack)"][2]),
        "numba run() isometric": ("run", "numba", L0, np.full(4 * T, L0)),
        "numba run() release": ("run", "numba", L_RELEASE,
                                single_protocols(4 * T)["fast release (slack)"][2]),
        "numpy step() sinusoid": ("step", "numpy", L0,
                                  L0 + 2.0 * np.sin(2.0 * np.pi * 5.0 * DT * k[:40])),
        "numpy step() release": ("step", "numpy", L_RELEASE,
                                 single_protocols(40)["fast release (slack)"][2]),
        "numba batch run() 100 cells sinusoid": (
            "batch", "numba", L0, single_protocols(500)["sinusoid 2 nm 5 Hz"][2]),
        "numba batch run() 100 cells release": (
            "batch", "numba", L_RELEASE, single_protocols(500)["fast release (slack)"][2]),
    }
    models = {}
    tags = [("against", other, None), ("this", this, None)]
    ext = extensions_on(this)
    tags.append(("this+ext", this, ext))
    for tag, mod, params in tags:
        for name, (kind, be, L_set, cmd) in cases.items():
            p = params if params is not None else mod.preset("thesis")
            if kind == "batch":
                hs = mod.HalfSarcomereBatch(p, 100, initial_length_nm=L_set, backend=be)
                hs.run(DT, np.ones(300), np.full(300, L_set))
                st = hs.get_state()
            else:
                hs = mod.HalfSarcomere(p, backend=be)
                st = settled(hs, L_set, 300)
                hs.step(DT, 1.0, L_set)  # the first step with a dt builds its constants
            models[tag, name] = (kind, hs, st, [float(c) for c in cmd], cmd)
    times = {key: [] for key in models}
    for _ in range(rounds):
        for key, (kind, hs, st, cmd_l, cmd) in models.items():
            hs.set_state(st)
            t = time.process_time()
            if kind == "batch":
                hs.run(DT, np.ones(cmd.size), cmd)
                times[key].append((time.process_time() - t) / (len(cmd_l) * 100) * 1e6)
                continue
            if kind == "run":
                hs.run(DT, np.ones(cmd.size), cmd)
            else:
                step = hs.step
                for c in cmd_l:
                    step(DT, 1.0, c)
            times[key].append((time.process_time() - t) / len(cmd_l) * 1e6)
    print(f"\n## This tree against another: CPU us per step (median of {rounds} interleaved "
          f"rounds, load average {os.getloadavg()[0]:.2f})\n")
    print("(batch rows: per half-sarcomere-step; 'this+ext': the thesis preset with the OFF "
          "state, parking and active titin on, docs/model.md)\n")
    print("| case | other | this | this / other | this+ext | this+ext / other |\n"
          "|---|---|---|---|---|---|")
    for name in cases:
        a = statistics.median(times["against", name])
        b = statistics.median(times["this", name])
        e = statistics.median(times["this+ext", name])
        print(f"| {name} | {fmt(a)} | {fmt(b)} | {b / a:.3f} | {fmt(e)} | {e / a:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--backend", choices=("both", "numpy", "numba"), default="both")
    ap.add_argument("--against", metavar="REV_OR_DIR",
                    help="time this tree's core against another's, in one process")
    args = ap.parse_args()
    if args.against:
        bench_against(load_core_from(args.against), 12 if args.quick else 40)
        return
    backends = ["numpy", "numba"] if args.backend == "both" else [args.backend]
    if "numba" in backends and not numba_available():
        print("numba is not installed: numpy backend only")
        backends = ["numpy"]
    q = args.quick
    repeats = 3 if q else 7
    T_fast, T_numpy, T_base = (2000, 60, 40) if q else (10000, 300, 150)
    cell_steps = {("numba", False): 100_000 if q else 1_000_000,
                  ("numba", True): 50_000 if q else 400_000,
                  ("numpy", False): 10_000 if q else 60_000,
                  ("numpy", True): 1_000 if q else 4_000}
    sizes = (1, 10, 100, 1000)
    import numba  # noqa: F401  (versions only)
    import scipy
    print(f"# bench_model: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start; "
          f"python {platform.python_version()}, numpy {np.__version__}, "
          f"numba {numba.__version__}, scipy {scipy.__version__}; "
          f"{'quick' if q else 'full'} run, medians of {repeats}")
    hs = HalfSarcomere(backend=backends[-1])
    print(f"# thesis preset, {hs.x_nm.size} strain bins, dt = {DT * 1e3:g} ms")
    t_all = time.perf_counter()
    if "numba" in backends:  # compile (or load from the cache) before timing
        HalfSarcomere(backend="numba").run(DT, np.ones(3), np.full(3, L0))
        HalfSarcomereBatch(n_cells=2, backend="numba").step(DT, 1.0, L0)

    rows, devs = bench_single(backends, T_fast, T_numpy, T_base, repeats)
    cols = [f"{be} {kind}" for be in backends for kind in ("step()", "run()")]
    cols.append("solve_ivp baseline")
    print("\n## One half-sarcomere: microseconds per step (median)\n")
    print("| protocol | slack steps | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 2) + "|")
    for name, pct, res in rows:
        print(f"| {name} | {pct:.0f} % | " + " | ".join(fmt(res[c]) for c in cols) + " |")
    print("\n## Speed-up ratios (same process)\n")
    rcols = [f"baseline / {c}" for c in cols[:-1]]
    if len(backends) == 2:
        rcols += ["numpy / numba step()", "numpy / numba run()"]
    print("| protocol | " + " | ".join(rcols) + " |")
    print("|---" * (len(rcols) + 1) + "|")
    for name, _, res in rows:
        vals = [res["solve_ivp baseline"] / res[c] for c in cols[:-1]]
        if len(backends) == 2:
            vals += [res["numpy step()"] / res["numba step()"],
                     res["numpy run()"] / res["numba run()"]]
        print(f"| {name} | " + " | ".join(f"{v:,.0f}x" if v >= 10 else f"{v:.2g}x"
                                          for v in vals) + " |")
    print("\nBaseline vs model over the baseline's steps: max |dF| / 1.62e5 N m^-2, "
          "max |dL| nm, slack flags differing:")
    for name, (dF, dL, ds) in devs.items():
        print(f"  {name}: {dF:.2e}, {dL:.2e} nm, {ds}")

    brows = bench_batches(backends, sizes, cell_steps, repeats)
    bcols = [c for c in ("numpy run()", "numba run()", "numba step()")
             if c.split()[0] in backends]
    print("\n## Batches: half-sarcomere-steps per second (median, one thread)\n")
    print("| cells | protocol | slack steps | " + " | ".join(bcols) + " |")
    print("|---" * (len(bcols) + 3) + "|")
    for N, slack, pct, res in brows:
        kind = "fast releases (slack-prone)" if slack else "sinusoids (no slack)"
        print(f"| {N} | {kind} | {pct:.0f} % | " + " | ".join(fmt(res[c]) for c in bcols)
              + " |")

    if "numba" in backends:
        single = max(res["numba step()"] for _, _, res in rows)
        big = min(res["numba run()"] for N, _, _, res in brows if N == 1000)
        print(f"\nTargets: single step() worst {single:.2f} us (<= 3: "
              f"{'met' if single <= 3 else 'NOT met'}); 1000-cell run() worst "
              f"{big:.3g} hs-steps/s (>= 1e6: {'met' if big >= 1e6 else 'NOT met'})")
    print(f"# total {time.perf_counter() - t_all:.0f} s, load average "
          f"{os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
