"""The command mux of the trajectory generator (twist_mux's rule on sim time)."""

from __future__ import annotations

import pytest

from wip_control.core.mux import CommandMux, MuxSource
from wip_control.core.watchdog import Freshness

TELEOP, SCRIPTED = 'cmd_vel', 'command/cmd_vel'


def _mux(timeout: float = 0.5) -> CommandMux:
    return CommandMux([MuxSource(SCRIPTED, 10, timeout), MuxSource(TELEOP, 100, timeout)])


def test_scripted_alone_behaves_like_one_source():
    m = _mux()
    assert m.current() == (0.0, 0.0) and m.stale and m.command is None
    assert m.check(0.0) is Freshness.UNCHANGED  # stale from the start
    assert m.receive(SCRIPTED, (0.0, -0.05), 0.0) is True
    assert m.receive(SCRIPTED, (0.1, -0.05), 0.02) is False
    assert m.check(0.02) is Freshness.BECAME_FRESH
    assert m.active == SCRIPTED and m.current() == (0.1, -0.05)
    assert m.check(0.52) is Freshness.UNCHANGED  # exactly at the timeout: still live
    assert m.check(0.5201) is Freshness.BECAME_STALE and m.active is None
    assert m.current() == (0.1, -0.05)  # the shaper ramps a stale command to zero


def test_teleop_overrides_while_live_then_hands_back():
    m = _mux()
    for k in range(100):  # scripted at 50 Hz over 2 s
        m.receive(SCRIPTED, (0.0, 0.0), 0.02 * k)
    m.receive(TELEOP, (0.3, 0.0), 0.5)
    assert m.check(0.5) is Freshness.BECAME_FRESH
    assert m.active == TELEOP and m.current() == (0.3, 0.0)
    assert m.live(0.9) == [TELEOP, SCRIPTED]  # highest priority first
    m.check(1.0)
    assert m.active == TELEOP  # 0.5 s old: still live
    m.check(1.01)
    assert m.active == SCRIPTED and m.current() == (0.0, 0.0) and not m.stale


def test_teleop_alone_goes_stale_after_its_timeout():
    m = _mux(timeout=0.5)
    m.receive(TELEOP, (0.3, 0.2), 1.0)
    assert m.check(1.1) is Freshness.BECAME_FRESH and m.current() == (0.3, 0.2)
    assert m.check(1.6) is Freshness.BECAME_STALE and m.stale
    m.set_timeout(TELEOP, 2.0)
    assert m.check(1.6) is Freshness.BECAME_FRESH  # a longer timeout makes it live again


def test_bad_sources_raise():
    with pytest.raises(ValueError, match='distinct'):
        CommandMux([MuxSource('a', 1, 0.5), MuxSource('a', 2, 0.5)])
    with pytest.raises(ValueError):
        CommandMux([])
    with pytest.raises(KeyError, match='unknown command source'):
        _mux().receive('other', (0.0, 0.0), 0.0)
