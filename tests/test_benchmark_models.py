"""The benchmark's model adapters: scaling to the soleus, the elastic tendon."""

from __future__ import annotations

import numpy as np
import pytest

from xbridge_ros.benchmark import force_velocity
from xbridge_ros.benchmark.calibration import isometric_force_N
from xbridge_ros.benchmark.models import resolve_model
from xbridge_ros.benchmark.muscle import CAT_SOLEUS
from xbridge_ros.benchmark.run import run_experiment


@pytest.mark.parametrize("name", ["thesis", "skeletal_fast_2state", "hill", "mujoco"])
def test_every_model_is_the_soleus_at_full_activation(name):
    m = resolve_model(name)
    F = isometric_force_N(m, 1.0)
    passive = isometric_force_N(m, 0.0)
    assert F - passive == pytest.approx(CAT_SOLEUS.max_isometric_force_N
                                        * CAT_SOLEUS.cos_alpha, rel=0.01)


def test_hill_scalar_and_array_forces_agree():
    m = resolve_model("hill")
    rng = np.random.default_rng(0)
    lf = rng.uniform(0.5, 1.6, 50)
    v = rng.uniform(-4, 4, 50)
    a = rng.uniform(0, 1, 50)
    vec = m.fiber_force_N(lf, v, a)
    sca = [m.fiber_force_scalar_N(*x) for x in zip(lf, v, a)]
    assert np.allclose(vec, sca, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["thesis", "skeletal_fast_2state", "hill"])
def test_elastic_tendon_takes_up_part_of_the_path(name):
    """With the elastic tendon the active fibre is shorter than with the rigid one, by
    the tendon's stretch, and the force is the tendon's at that stretch."""
    from xbridge_ros.core.mtu import TendonParams

    m = resolve_model(name)
    p = force_velocity.protocol(force_velocity.trials()[1])  # a shortening ramp
    p.duration_s = 1.4  # up to just before the ramp
    rigid = m.simulate([p], elastic_tendon=False)[0]
    elastic = m.simulate([p], elastic_tendon=True)[0]
    k = -1
    assert elastic.fiber_length_norm[k] < rigid.fiber_length_norm[k] - 1e-3
    mu = CAT_SOLEUS
    tendon = TendonParams.degroote2016(mu.tendon_slack_length_m, mu.max_isometric_force_N,
                                       mu.tendon_strain_at_max_isometric_force)
    lopt, ca = mu.optimal_fiber_length_m, mu.cos_alpha
    path = (p.fiber_length_norm0 * lopt * ca + mu.tendon_slack_length_m
            + p.path_m(elastic.t_s[k:]))[0]
    # the fibre length of the cross-bridge model is its half-sarcomere length / L0
    L_T = path - elastic.fiber_length_norm[k] * lopt * ca
    assert elastic.force_N[k] == pytest.approx(tendon.force_N(L_T), rel=1e-3, abs=1e-3)
    assert elastic.force_N[k] > 1.0


def test_mujoco_is_rigid_only_and_says_so():
    r = run_experiment("force_velocity", resolve_model("mujoco"), quick=True,
                       elastic_tendon=True)
    assert r["tendon"] == "rigid" and "rigid tendon" in r["note"]
