"""Periodic tasks of the spin loop (:mod:`wip_control.ros.scheduler`, pure): fed a fake clock."""

import pytest

from wip_control.ros.scheduler import Periodic


class Clock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def task(period: float, clock: Clock) -> tuple[Periodic, list[float]]:
    fired: list[float] = []
    return Periodic(period, fired.append, clock), fired


def test_fires_once_per_period_with_its_lateness():
    clock = Clock()
    p, fired = task(0.1, clock)
    for t in (0.05, 0.099):
        clock.t = t
        p.poll()
    assert fired == []
    clock.t = 0.13
    p.poll()
    assert fired == [pytest.approx(0.03)]
    clock.t = 0.2  # next due at 0.2: the schedule keeps its phase, not 0.23
    p.poll()
    assert fired == [pytest.approx(0.03), pytest.approx(0.0)]


def test_late_by_more_than_a_period_skips_instead_of_bursting():
    clock = Clock()
    p, fired = task(0.1, clock)
    clock.t = 0.55  # five periods missed
    p.poll()
    p.poll()
    assert fired == [pytest.approx(0.45)]
    clock.t = 0.64
    p.poll()
    assert len(fired) == 1  # re-anchored at 0.55: next due 0.65
    clock.t = 0.65
    p.poll()
    assert len(fired) == 2


def test_a_clock_that_jumps_back_reanchors_without_firing():
    clock = Clock(100.0)
    p, fired = task(1.0, clock)
    clock.t = 3.0  # a new sim run: time restarted
    p.poll()
    assert fired == []
    clock.t = 3.99
    p.poll()
    assert fired == []
    clock.t = 4.0
    p.poll()
    assert fired == [pytest.approx(0.0)]


def test_reset_changes_the_period_from_now():
    clock = Clock()
    p, fired = task(1.0, clock)
    clock.t = 0.5
    p.reset(0.2)
    clock.t = 0.69
    p.poll()
    assert fired == []
    clock.t = 0.7
    p.poll()
    assert len(fired) == 1


@pytest.mark.parametrize('period', [0.0, -1.0, float('nan')])
def test_a_period_that_is_not_positive_is_rejected(period):
    with pytest.raises(ValueError, match='period'):
        Periodic(period, lambda late: None, Clock())
