"""Activation for a target mean force: every model's isometric force is affine in its
activation (cross-bridge: the bound fraction scales with f_act; Hill and MuJoCo: a fl fv
+ passive), so two isometric holds (a = 0 and a = 1) at the starting length give it."""

from __future__ import annotations

import numpy as np

from .models import MuscleModel
from .protocols import ramp_protocol

#: Hold of each calibration trial, s (the force is read over its last tenth).
CALIBRATION_HOLD_S = 0.6


def isometric_force_N(model: MuscleModel, activation: float, fiber_length_norm0: float = 1.0,
                      elastic_tendon: bool = False, hold_s: float = CALIBRATION_HOLD_S
                      ) -> float:
    """Steady isometric path force (N) at a constant activation and starting length."""
    p = ramp_protocol("isometric", 0.0, 0.0, 0.0, 1.0, hold_s, hold_activation=activation,
                      fiber_length_norm0=fiber_length_norm0, settle_s=0.0)
    tr = model.simulate([p], elastic_tendon)[0]
    k = tr.t_s >= 0.9 * hold_s
    return float(np.mean(tr.force_N[k]))


def activation_for_force(model: MuscleModel, force_N: float, fiber_length_norm0: float = 1.0,
                         elastic_tendon: bool = False) -> float:
    """Activation (clipped to [0, 1]) whose isometric force is force_N at the start length."""
    f0 = isometric_force_N(model, 0.0, fiber_length_norm0, elastic_tendon)
    f1 = isometric_force_N(model, 1.0, fiber_length_norm0, elastic_tendon)
    if f1 - f0 <= 0:
        return 1.0
    return float(np.clip((force_N - f0) / (f1 - f0), 0.0, 1.0))
