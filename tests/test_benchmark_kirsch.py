"""The Kirsch 1994 impedance benchmark: protocol, identification, data, the Hill result."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from xbridge_ros.benchmark import kirsch
from xbridge_ros.benchmark.data import DataTableError, load_table, parse_table
from xbridge_ros.benchmark.identification import band, identify, spectra
from xbridge_ros.benchmark.models import MuscleModel, Trace, resolve_model
from xbridge_ros.benchmark.protocols import (
    KIRSCH_PADDING,
    KIRSCH_SAMPLE_RATE_HZ,
    KIRSCH_SAMPLES,
    kirsch_protocol,
    kirsch_waveform,
)


@pytest.mark.parametrize("A", [0.4, 0.8, 1.6])
@pytest.mark.parametrize("bw", [15.0, 35.0, 90.0])
def test_waveform_statistics(A, bw):
    t, y = kirsch_waveform(A, bw)
    assert len(y) == KIRSCH_SAMPLES == 2048
    assert t[1] - t[0] == pytest.approx(1 / KIRSCH_SAMPLE_RATE_HZ)
    assert t[-1] + t[1] == pytest.approx(6.15, abs=0.01)  # 2048 samples at 333 Hz
    assert np.max(np.abs(y)) == pytest.approx(A)  # peak amplitude
    assert np.all(y[:KIRSCH_PADDING] == 0.0)  # causal filter of zeros
    # the band: the power above 2 x bw is a small part (2nd-order roll-off)
    f = np.fft.rfftfreq(len(y), t[1])
    P = np.abs(np.fft.rfft(y)) ** 2
    assert P[f > 2.5 * bw].sum() / P.sum() < 0.12
    assert P[f <= bw].sum() / P.sum() > 0.6
    # the same seed gives the same waveform; another seed another one
    assert np.array_equal(y, kirsch_waveform(A, bw)[1])
    assert not np.array_equal(y, kirsch_waveform(A, bw, seed=1)[1])


def test_protocol_plays_the_samples_with_a_velocity():
    p = kirsch_protocol(0.8, 35.0, 0.3)
    ts, ys = p.meta["sample_times_s"], p.meta["samples_mm"]
    assert np.allclose(p.path_m(ts) * 1e3, ys, atol=1e-12)
    tt = np.linspace(0.5, 5.5, 20001)
    num = np.gradient(p.path_m(tt), tt)[1:-1]  # central differences (inside)
    assert np.allclose(p.velocity_m_per_s(tt)[1:-1], num, atol=2e-3 * np.abs(num).max())
    assert p.hold_activation == 0.3 and p.settle_s > 0


@dataclass
class SpringDamper(MuscleModel):
    """A known linear spring-damper on the path: F = F0 + K x + B dx/dt (N, mm)."""

    K_N_per_mm: float = 2.0
    B_N_s_per_mm: float = 0.02
    F0_N: float = 5.0

    @property
    def dt_s(self) -> float:
        return 2e-4

    def _simulate(self, protocols, elastic):
        out = []
        for p in protocols:
            t = np.arange(0.0, p.duration_s + self.dt_s, self.dt_s)
            x, v = p.path_m(t) * 1e3, p.velocity_m_per_s(t) * 1e3
            F = self.F0_N + self.K_N_per_mm * x + self.B_N_s_per_mm * v
            out.append(Trace(t, F, 1 + x, x * 1e-3, np.ones_like(t)))
        return out, sum(len(o.t_s) for o in out)


@pytest.mark.parametrize("K,B", [(2.0, 0.02), (0.5, 0.005), (8.0, 0.001)])
def test_identification_recovers_a_known_spring_damper(K, B):
    r = kirsch.run(SpringDamper(name="sd", K_N_per_mm=K, B_N_s_per_mm=B), quick=True)
    for c in r["cells"]:
        assert c["K_N_per_mm"] == pytest.approx(K, rel=0.02)
        assert c["B_N_s_per_mm"] == pytest.approx(B, rel=0.02)
        assert c["vaf"] > 0.999
        assert c["band_hz"][0] >= 4.0 and c["band_hz"][1] <= c["bandwidth_hz"]


def test_incoherent_band_shrinks_and_noise_lowers_vaf():
    rng = np.random.default_rng(3)
    p = kirsch_protocol(0.8, 35.0, 0.3)
    t = np.arange(0, p.duration_s, 1e-3)
    x, v = p.path_m(t) * 1e3, p.velocity_m_per_s(t) * 1e3
    y = 2.0 * x + 0.01 * v + rng.normal(0, 1.0, len(t))
    imp = identify(x, y, v, 1000.0, 35.0)
    assert imp.vaf < 0.9
    f, H, coh = spectra(x, y, 1000.0)
    idx = band(f, coh, 35.0)
    assert coh[idx[0]] >= 0.67 and coh[idx[-1]] >= 0.67


def test_data_lines_match_the_published_fig12_fit():
    lines = kirsch.data_lines()
    K = lines[(0.8, 35.0)]["K"]
    B = lines[(0.8, 35.0)]["B"]
    # BENCHMARKS.md: K = 0.440 F + 0.275 N/mm, B = 0.00311 F + 0.00429 N s/mm
    assert K["slope"] == pytest.approx(0.440, abs=0.001)
    assert K["intercept"] == pytest.approx(0.275, abs=0.001)
    assert B["slope"] == pytest.approx(0.00311, abs=2e-5)
    assert B["intercept"] == pytest.approx(0.00429, abs=2e-5)
    assert "K" not in lines[(0.8, 90.0)]  # no stiffness data for that cell
    assert all("B" in d for d in lines.values())


def test_every_table_names_its_source():
    from xbridge_ros.benchmark.data import DATA_DIR, source_of

    for path in sorted(DATA_DIR.glob("*.csv")):
        t = load_table(path.name)
        s = source_of(t)
        assert s["repository"].startswith("github.com/mjhmilla/Millard2023VexatMuscle")
        assert len(s["commit"]) == 40 and s["files"] and s["figure"]
        assert path.stat().st_size < 100_000


def test_a_table_missing_a_column_is_one_line():
    text = "# source repository: x\nfigure,amplitude_mm,force_N\n12,0.8,1.0\n"
    with pytest.raises(DataTableError, match=r"^data table t.csv: missing column "
                                             r"'K_N_per_mm' \(has figure, amplitude_mm, "
                                             r"force_N\)$"):
        parse_table(text, "t.csv", ("force_N", "K_N_per_mm"))
    with pytest.raises(DataTableError, match="cannot read"):
        load_table("no_such_table.csv")


def test_hill_has_next_to_no_stiffness():
    """The known result: a Hill muscle's stiffness is only the slope of its force-length
    curve (near zero at l_opt), far below the data (BENCHMARKS.md: 1/56)."""
    r = kirsch.run(resolve_model("hill"), quick=True)
    for c in r["cells"]:
        assert c["K_over_data"] < 0.15, c
        assert c["B_N_s_per_mm"] > 0  # its damping is the force-velocity slope
    assert r["scores"]["K_factor_fit"]["value"] > 6


def test_scores_split_fit_and_validation():
    r = kirsch.run(resolve_model("skeletal_fast_2state"), quick=True)
    splits = {(c["amplitude_mm"], c["bandwidth_hz"]): c["split"] for c in r["cells"]}
    assert splits[(0.8, 35.0)] == "fit" and splits[(1.6, 15.0)] == "validation"
    assert {s["split"] for s in r["scores"].values()} == {"fit", "validation"}
    for c in r["cells"]:
        for key in ("amplitude_mm", "bandwidth_hz", "force_N", "K_N_per_mm",
                    "B_N_s_per_mm", "vaf", "data_K_N_per_mm", "data_B_N_s_per_mm", "split"):
            assert key in c
        assert c["force_N"] == pytest.approx(c["target_force_N"], rel=0.2)
