"""The presets of issue 24: skeletal_fast (refitted with the OFF state and titin),
skeletal_fast_2state (issue 15's set, unchanged) and cat_soleus; their files and their
documented goal figures (docs/fitting.md, docs/figures/*_goals.json)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from xbridge_ros.core.params import HalfSarcomereParams, preset, preset_names
from xbridge_ros.fitting.curves import HISTORY_GOALS, history_goals, load_tune_spec

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "config" / "fits"
FIGS = ROOT / "docs" / "figures"


def same_values(a: HalfSarcomereParams, b: HalfSarcomereParams) -> bool:
    return a.to_dict() | {"description": ""} == b.to_dict() | {"description": ""}


@pytest.mark.parametrize("name", ["skeletal_fast", "skeletal_fast_2state", "cat_soleus"])
def test_preset_equals_its_params_file(name):
    assert name in preset_names()
    assert same_values(preset(name), HalfSarcomereParams.from_yaml(FITS / f"{name}_params.yaml"))


def test_two_state_set_is_issue_15s_skeletal_fast():
    """The values issue 15 shipped as skeletal_fast (so its recordings and figures replay)."""
    p = preset("skeletal_fast_2state")
    assert p.attach_rate_per_s == 106.1415985968332
    assert p.compliance_factor == 0.1000107280738934
    assert p.head_density_per_m2 == 4.021614280948126e+16
    assert not p.off_state and not p.titin_on and p.rate_set == "thesis"


def test_new_presets_use_the_extensions_and_their_tune_spec():
    for name in ("skeletal_fast", "cat_soleus"):
        p = preset(name)
        assert p.off_state and p.titin_on and p.recommended_dt_s > 0
        # reset starts from the OFF pool's resting steady state
        assert p.initial_off_fraction == pytest.approx(
            p.k_to_off_per_s / (p.k_to_off_per_s + p.k_to_on_per_s), rel=1e-3)
    spec = load_tune_spec(str(FITS / "skeletal_fast_history.yaml"))
    fitted = preset("skeletal_fast")
    for k, (_, lo, hi) in spec["free"].items():
        assert lo <= getattr(fitted, k) <= hi, k


@pytest.mark.parametrize("name", ["skeletal_fast"])
def test_documented_goal_figures_hold(name):
    """docs/figures/<name>_goals.json, recomputed (without its fine-dt check)."""
    doc = json.loads((FIGS / f"{name}_goals.json").read_text())
    r = history_goals(preset(name), fine_dt_s=None)
    assert set(doc["goals"]) == set(HISTORY_GOALS)
    for k, g in r["goals"].items():
        assert g["value"] == pytest.approx(doc["goals"][k]["value"], rel=1e-6, abs=1e-9), k
        assert g["met"] == doc["goals"][k]["met"], k


def test_cat_soleus_spec_loads_fits_the_fit_split_only_and_holds_its_values():
    from xbridge_ros.fitting import load_spec

    spec = load_spec(FITS / "cat_soleus.yaml")
    assert spec.dt_s == preset("cat_soleus").recommended_dt_s
    fitted = HalfSarcomereParams.from_yaml(FITS / "cat_soleus_params.yaml")
    for p in spec.parameters:
        assert p.lower <= getattr(fitted, p.name) <= p.upper, p.name
    kinds = {t.kind for t in spec.targets}
    assert kinds == {"benchmark", "force_velocity"}
    fv = next(t for t in spec.targets if t.kind == "force_velocity")
    # the steady readout: one pass of the strain grid at the base's compliance
    assert fv.ramp_length_nm(spec.base) == pytest.approx(
        (spec.base.x_max_nm - spec.base.x_min_nm) / spec.base.compliance_factor)
