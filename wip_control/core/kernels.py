"""Compiled per-message laws for the scalar cores, chosen per process with ``WIP_KERNELS``.

By default (``WIP_KERNELS`` unset or ``numpy``) every core evaluates its law with NumPy and
plain Python floats. With ``WIP_KERNELS=compiled`` the trajectory generator's AGICT law
(:meth:`wip_control.core.honn.AGICT.law`, both laws and every option) runs as the batch
engine's compiled twin (:func:`wip_control.core.compiled._agict_law`, numba, no fastmath) on the
same state array. The twin performs the same operations in the same order, but a compiled
``tanh`` and a sequential dot product round differently from NumPy's, so the two choices agree
to rounding (``test/closed_loop/test_kernels.py``: <= 1e-9 over whole runs of eight AGICT
variants of both configurations), not bit for bit.

The choice is read once per core, when it is built. The ROS nodes and the in-process loop read
the same variable, so a lockstep graph reproduces the in-process run of the same environment
exactly (``test/ros/test_lockstep_equality.py``); comparing a graph and a loop that chose
differently is comparing to rounding.

What it costs and buys (README "Executor and performance knobs"): the law takes ~3 us instead
of ~17 hot, and the generator process pays numba's import and the cached kernel's load at its
start (~0.5 s of CPU; the first process after an edit of ``compiled.py`` compiles it, a few s).
``compiled`` without numba installed is an error, not a silent fall back to slow Python.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import os
from typing import Any

import numpy as np

#: The environment variable and its values.
ENV = 'WIP_KERNELS'
NUMPY, COMPILED = 'numpy', 'compiled'
CHOICES = (NUMPY, COMPILED)


class KernelChoiceError(ValueError):
    """``WIP_KERNELS`` names no choice, or ``compiled`` cannot be had (the message says why)."""


def selected() -> str:
    """The choice of this process: ``numpy`` (the default) or ``compiled``."""
    value = os.environ.get(ENV, '').strip().lower() or NUMPY
    if value not in CHOICES:
        raise KernelChoiceError(f'{ENV}={os.environ.get(ENV)!r}: expected one of '
                                f'{", ".join(CHOICES)}')
    return value


def use_compiled() -> bool:
    """Whether the cores built now use the compiled laws (raises :class:`KernelChoiceError`
    for ``compiled`` without numba)."""
    if selected() != COMPILED:
        return False
    from wip_control.core import compiled

    if not compiled.COMPILED:
        raise KernelChoiceError(f'{ENV}=compiled needs numba, which is not installed here '
                                f'(pip install numba, or unset {ENV})')
    return True


class AGICTKernel:
    """:meth:`AGICT.law` as :func:`wip_control.core.compiled._agict_law` (see the module
    docstring): the parameters packed once, scratch arrays kept, a fresh derivative array per
    call (the caller keeps it until the next step). Built by the AGICT itself, which hands
    over its basis' factor indices and its output type (this module sits below
    :mod:`wip_control.core.honn`)."""

    def __init__(self, agict: Any, indices: Sequence[np.ndarray], output: type) -> None:
        # (Any: the AGICT and its types live in core.honn, which imports this module.)
        from wip_control.core import compiled

        p = agict.params
        unknown = sorted({f.name for f in dataclasses.fields(p)} - compiled.AGICT_FIELDS)
        if unknown:  # a field the compiled law does not mirror yet
            raise KernelChoiceError(f'{ENV}=compiled: the compiled AGICT law does not '
                                    f'implement agict.{", agict.".join(unknown)} '
                                    f'(unset {ENV})')
        self._law = compiled._agict_law
        self.ap, self.av = compiled.pack_agict(p, agict)
        self.E = compiled.factor_table(agict.basis.exponents, indices)
        self.powers = np.ones((agict.basis.max_order + 1, 6))
        self.S = np.zeros(p.neurons)
        self.zin = np.zeros(6)
        self._output = output

    def law(self, state: np.ndarray, desired: Any, s: float, v: float, tilt: float,
            tilt_rate: float) -> Any:
        dot = np.empty(state.shape[0])
        tilt_d, tilt_rate_d, acc, x_r, v_r, w_norm, honn, linear = self._law(
            state, desired.x_d, desired.v_d, desired.a_d, s, v, tilt, tilt_rate, self.ap,
            self.av, self.E, self.powers, self.S, self.zin, dot)
        return self._output(tilt_d, tilt_rate_d, acc, x_r, v_r, honn, linear, w_norm, dot)
