"""External disturbances of Section VI and their generalised form ``f_d`` (eq 17).

The paper applies ``d_alpha = 0.5 sin(t)`` on the pendulum and
``d_v = [0.3 cos(2t), 0.3 sin(t/2), 0.3 sin(t)]`` on the platform coordinates ``q_v = [theta, x,
y]``. With ``Phi = [[1, 0], [0, cos(theta)], [0, sin(theta)]]`` (the null space of the
constraint eq 11) the generalised disturbance of eq 17 is::

    f_d = [d_v1,  d_v2 cos(theta) + d_v3 sin(theta),  d_alpha]

Each component is a sinusoid ``a sin(w t + phase)`` (a cosine is a phase of pi/2); random phases
for robustness sweeps come from a seeded generator, never from a global one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
import math

import numpy as np

from wip_sim.fields import check_fields, HALF_PI, param


@dataclass(frozen=True)
class Sinusoid:
    """``amplitude * sin(frequency * t + phase)``; amplitude in the unit of the channel."""

    amplitude: float = param(0.0, unit='channel unit (N*m or N)')
    frequency: float = param(0.0, unit='rad/s')
    phase: float = param(0.0, unit='rad')

    def __post_init__(self) -> None:
        check_fields(self, 'disturbance')

    def __call__(self, t: float) -> float:
        if self.amplitude == 0.0:
            return 0.0
        return self.amplitude * math.sin(self.frequency * t + self.phase)



@dataclass(frozen=True)
class DisturbanceParams:
    """Disturbances on the platform (``d_v``, three channels) and the pendulum (``d_alpha``).

    Defaults are the Section VI values. ``scale`` multiplies every amplitude (0 turns all off).
    """

    d_v1: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 2.0, HALF_PI))  # 0.3 cos 2t
    d_v2: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 0.5, 0.0))      # 0.3 sin t/2
    d_v3: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 1.0, 0.0))      # 0.3 sin t
    d_alpha: Sinusoid = field(default_factory=lambda: Sinusoid(0.5, 1.0, 0.0))   # 0.5 sin t
    scale: float = param(1.0, unit='1', lo=0.0)

    def __post_init__(self) -> None:
        check_fields(self, 'disturbance')

    @cached_property
    def terms(self) -> tuple[tuple[float, float, float], ...]:
        """``(scale * amplitude, frequency, phase)`` of d_v1, d_v2, d_v3, d_alpha."""
        return tuple((self.scale * s.amplitude, s.frequency, s.phase)
                     for s in (self.d_v1, self.d_v2, self.d_v3, self.d_alpha))

    def with_random_phases(self, rng: np.random.Generator) -> DisturbanceParams:
        """Copy with every phase drawn uniformly in [0, 2 pi) from ``rng``."""
        def redraw(s: Sinusoid) -> Sinusoid:
            return Sinusoid(s.amplitude, s.frequency, float(rng.uniform(0.0, 2.0 * math.pi)))
        return DisturbanceParams(redraw(self.d_v1), redraw(self.d_v2), redraw(self.d_v3),
                                 redraw(self.d_alpha), self.scale)


NO_DISTURBANCE = DisturbanceParams(scale=0.0)


def generalized_disturbance(t: float, heading: float,
                            p: DisturbanceParams) -> tuple[float, float, float]:
    """``f_d = [d1_bar, d2_bar, d3_bar]`` of eq 17 at time ``t`` (s) and heading (rad)."""
    if p.scale == 0.0:
        return (0.0, 0.0, 0.0)
    (a1, w1, f1), (a2, w2, f2), (a3, w3, f3), (a4, w4, f4) = p.terms
    sin = math.sin
    return (a1 * sin(w1 * t + f1),
            a2 * sin(w2 * t + f2) * math.cos(heading) + a3 * sin(w3 * t + f3) * sin(heading),
            a4 * sin(w4 * t + f4))
