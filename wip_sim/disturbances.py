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
import math

import numpy as np


@dataclass(frozen=True)
class Sinusoid:
    """``amplitude * sin(frequency * t + phase)``; amplitude in the unit of the channel."""

    amplitude: float = 0.0
    frequency: float = 0.0  # rad/s
    phase: float = 0.0      # rad

    def __post_init__(self) -> None:
        for name in ('amplitude', 'frequency', 'phase'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'disturbance {name} must be a finite number, got {value!r}')

    def __call__(self, t: float) -> float:
        if self.amplitude == 0.0:
            return 0.0
        return self.amplitude * math.sin(self.frequency * t + self.phase)


HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class DisturbanceParams:
    """Disturbances on the platform (``d_v``, three channels) and the pendulum (``d_alpha``).

    Defaults are the Section VI values. ``scale`` multiplies every amplitude (0 turns all off).
    """

    d_v1: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 2.0, HALF_PI))  # 0.3 cos 2t
    d_v2: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 0.5, 0.0))      # 0.3 sin t/2
    d_v3: Sinusoid = field(default_factory=lambda: Sinusoid(0.3, 1.0, 0.0))      # 0.3 sin t
    d_alpha: Sinusoid = field(default_factory=lambda: Sinusoid(0.5, 1.0, 0.0))   # 0.5 sin t
    scale: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.scale, (int, float)) or not math.isfinite(self.scale) \
                or self.scale < 0.0:
            raise ValueError(f'disturbance.scale must be finite and >= 0, got {self.scale!r}')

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
    k = p.scale
    d1 = k * p.d_v1(t)
    d2 = k * (p.d_v2(t) * math.cos(heading) + p.d_v3(t) * math.sin(heading))
    d3 = k * p.d_alpha(t)
    return (d1, d2, d3)
