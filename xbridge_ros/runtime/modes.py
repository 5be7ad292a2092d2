"""What a muscle of each mode takes and gives: command and output keys (no rclpy).

The keys are the relative topic names of muscle_node (and the channel keys of its
recordings). A mode is (``mode``: length | mtu | force, ``activation_input``: direct |
calcium, spindle on/off), the :class:`~xbridge_ros.core.driver.DriverConfig` fields
``mode``, ``activation`` and ``spindle``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: Outputs of every mode, in publishing order.
BASE_OUTPUTS = ("force", "bound_fraction", "slack", "hs_length")
#: Outputs added by mtu mode.
MTU_OUTPUTS = ("fiber_length", "tendon_length")
#: Outputs added by the spindle.
SPINDLE_OUTPUTS = ("spindle/ia_rate", "spindle/ii_rate")
#: Every output key, in publishing order.
ALL_OUTPUTS = BASE_OUTPUTS + MTU_OUTPUTS + SPINDLE_OUTPUTS
#: The length-side command topic of each mode.
LENGTH_SIDE_COMMANDS = {"length": "length_cmd", "mtu": "mtu_length_cmd", "force": "force_cmd"}
#: Every command topic key.
ALL_COMMANDS = ("activation", "calcium", "length_cmd", "mtu_length_cmd", "force_cmd",
                "gamma_dynamic", "gamma_static")


def mode_topics(mode: str, activation_input: str, spindle: bool
                ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(command keys, output keys) of a mode, relative topic names, in order.

    Args:
        mode: ``length``, ``mtu`` or ``force``.
        activation_input: ``direct`` or ``calcium``.
        spindle: whether the spindle is enabled.
    """
    cmds = ("activation" if activation_input == "direct" else "calcium",
            LENGTH_SIDE_COMMANDS[mode])
    outs = BASE_OUTPUTS + (MTU_OUTPUTS if mode == "mtu" else ())
    if spindle:
        cmds += ("gamma_dynamic", "gamma_static")
        outs += SPINDLE_OUTPUTS
    return cmds, outs


def is_plain_length_mode(cfg: Any) -> bool:
    """True for length mode, direct activation, no spindle: the loop then steps a bare
    :class:`~xbridge_ros.core.model.HalfSarcomere` (bit-identical to the driver in this
    mode, and about 1.8 us per step cheaper)."""
    return cfg.mode == "length" and cfg.activation == "direct" and not cfg.spindle


def published_outputs(out: Mapping[str, Any], mode: str, area_m2: float,
                      spindle: bool) -> dict[str, Any]:
    """What muscle_node publishes for the outputs ``out`` of a MuscleDriver step.

    Args:
        out: :meth:`MuscleDriver.step` outputs.
        mode: the driver mode (``length``, ``mtu``, ``force``).
        area_m2: the node's ``cross_section_area_m2`` (0: force as stress, N m^-2).
        spindle: whether the spindle outputs are published.

    Returns:
        output key -> value: ``force`` (the tendon force in N in mtu mode; else stress
        N m^-2 times the area when > 0), ``bound_fraction``, ``slack`` (bool),
        ``hs_length`` (nm); mtu mode adds ``fiber_length``, ``tendon_length`` (m); the
        spindle adds ``spindle/ia_rate``, ``spindle/ii_rate`` (spikes/s).
    """
    stress = out["stress_N_per_m2"]
    if mode == "mtu":
        force = out["force"]
    else:
        force = stress * area_m2 if area_m2 > 0 else stress
    v = {"force": force, "bound_fraction": out["bound_fraction"], "slack": bool(out["slack"]),
         "hs_length": out["hs_length_nm"]}
    if mode == "mtu":
        v["fiber_length"] = out["fiber_length_m"]
        v["tendon_length"] = out["tendon_length_m"]
    if spindle:
        v["spindle/ia_rate"] = out["ia_rate_spikes_per_s"]
        v["spindle/ii_rate"] = out["ii_rate_spikes_per_s"]
    return v


#: The cross-section area, m^2 (1 cm^2), that muscle_node's ``muscle_states`` gives a
#: muscle whose ``cross_section_area_m2`` is 0, so that its ``effort`` is in N for every
#: muscle (REP 103): at the thesis preset's isometric stress of about 1.62e5 N m^-2 a fully
#: active muscle pulls about 16 N (a small mammalian muscle; the cat soleus is of this
#: order). Here, below the node and the replay, so that both scale effort the same way.
DEFAULT_AREA_M2 = 1e-4


def effort_scale(area_m2):
    """The factor from a muscle's published ``force`` to its ``muscle_states`` effort in N:
    1 where it has an area (its force is in N already), else :data:`DEFAULT_AREA_M2`
    (its force is a stress). Works on floats and numpy arrays of areas."""
    import numpy as np
    return np.where(np.asarray(area_m2) > 0, 1.0, DEFAULT_AREA_M2)

