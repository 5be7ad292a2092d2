"""The muscle of the experiments: cat soleus as a musculotendon unit (SI units).

Numbers (BENCHMARKS.md; the VEXAT model's feline soleus, Millard, Franklin & Herzog):
optimal fibre length 42.86 mm (27 mm / 0.63, Herzog & Leonard 2002's text), pennation
7 deg at l_opt, maximum isometric force 21.6 N, tendon strain 4.6 % at that force, Vmax
4.65 l_opt/s (VEXAT's fit; used by the Hill muscle). Tendon slack length 30.45 mm: the
VEXAT scripts' value (Scott & Loeb's 27 mm scaled by 42.86 / 38;
``parameters/getFelineSoleusMusculotendonProperties.m``); BENCHMARKS.md's "about 34.5 mm"
is not what those scripts use.

Pennation is held at its constant angle: the fibre's length along the path is
l_f cos(alpha) and its force along the path F_f cos(alpha). (The constant-thickness model
of VEXAT lets alpha fall as the fibre lengthens; at 7 deg the difference is below 0.1 % of
length change.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SoleusMTU:
    """Architecture of the cat soleus (units in the names)."""

    optimal_fiber_length_m: float = 0.04286
    pennation_rad: float = math.radians(7.0)
    max_isometric_force_N: float = 21.6
    tendon_slack_length_m: float = 0.03045
    tendon_strain_at_max_isometric_force: float = 0.046
    max_shortening_velocity_lopt_per_s: float = 4.65

    @property
    def cos_alpha(self) -> float:
        """cos of the pennation angle (constant)."""
        return math.cos(self.pennation_rad)

    def rest_path_length_m(self, fiber_length_norm: float = 1.0) -> float:
        """Path length with the fibre at fiber_length_norm * l_opt and the tendon at slack, m."""
        return (fiber_length_norm * self.optimal_fiber_length_m * self.cos_alpha
                + self.tendon_slack_length_m)


CAT_SOLEUS = SoleusMTU()
