"""Declared parameters (wip_sim.fields): each rule rejects a bad value naming the field and
accepts its edge values; every config field carries its declaration."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math

import pytest

from wip_control.core.config import ConfigError, load_config, NODE_CONFIGS, parameter_specs
from wip_sim.fields import (
    check_bool,
    check_choice,
    check_fields,
    check_int,
    check_number,
    check_numbers,
    check_strings,
    param,
    spec_of,
)


@pytest.mark.parametrize('value, kwargs, match', [
    (0.0, {'lo': 0.0, 'lo_open': True}, r'g\.x must be finite and > 0, got 0\.0'),
    (-1e-12, {'lo': 0.0}, r'g\.x must be finite and >= 0'),
    (1.0, {'hi': 1.0, 'hi_open': True}, r'g\.x must be finite and < 1'),
    (2.0, {'lo': 0.0, 'hi': 1.0}, r'g\.x must be finite and in \[0, 1\]'),
    (math.inf, {}, r'g\.x must be finite, got inf'),
    (-math.inf, {'lo': 0.0, 'inf': 'off'}, r'g\.x must be >= 0 \(inf: off\)'),
    (math.nan, {'inf': 'off'}, r'g\.x must be a number \(inf: off\), got nan'),
    (True, {}, r'g\.x must be a number, got True'),
    ('1.0', {}, r'g\.x must be a number'),
    (math.pi / 2, {'lo': 0.0, 'hi': math.pi / 2, 'lo_open': True, 'hi_open': True},
     r'g\.x must be finite and in \(0, pi/2\)'),
])
def test_check_number_rejects_a_bad_value_naming_the_field(value, kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_number('g.x', value, **kwargs)


@pytest.mark.parametrize('value, kwargs', [
    (0.0, {'lo': 0.0}),                          # closed bound: the edge itself
    (1.0, {'lo': 0.0, 'hi': 1.0}),
    (5e-324, {'lo': 0.0, 'lo_open': True}),      # smallest positive double is > 0
    (math.inf, {'lo': 0.0, 'lo_open': True, 'inf': 'off'}),
    (-1e308, {}),
    (3, {'lo': 0.0}),                            # an int is a number
])
def test_check_number_accepts_edge_values(value, kwargs):
    assert check_number('g.x', value, **kwargs) == float(value)


def test_check_int_ranges_and_types():
    assert check_int('g.n', 1, lo=1, hi=10) == 1 and check_int('g.n', 10, lo=1, hi=10) == 10
    with pytest.raises(ValueError, match=r'g\.n must be an integer in \[1, 10\], got 0'):
        check_int('g.n', 0, lo=1, hi=10)
    with pytest.raises(ValueError, match=r'g\.n must be an integer >= 1, got 1\.0'):
        check_int('g.n', 1.0, lo=1)
    with pytest.raises(ValueError, match=r'g\.n must be an integer, got True'):
        check_int('g.n', True)


def test_check_numbers_lengths_and_elements():
    assert check_numbers('g.v', [1, 2.5], length=2, lo=0.0) == (1.0, 2.5)
    with pytest.raises(ValueError, match=r'g\.v must be a list of 2 numbers'):
        check_numbers('g.v', [1.0], length=2)
    with pytest.raises(ValueError, match=r'g\.v must be a non-empty list of numbers'):
        check_numbers('g.v', [], min_length=1)
    with pytest.raises(ValueError, match=r'g\.v\[1\] must be finite and > 0, got inf'):
        check_numbers('g.v', [1.0, math.inf], lo=0.0, lo_open=True)
    with pytest.raises(ValueError, match=r'g\.v must be a list of 2 numbers'):
        check_numbers('g.v', 'ab', length=2)  # a string is not a list of numbers


def test_check_choice_bool_and_strings():
    assert check_choice('g.s', 'a', ('a', 'b')) == 'a'
    with pytest.raises(ValueError, match=r"g\.s must be one of \('a', 'b'\), got 'c'"):
        check_choice('g.s', 'c', ('a', 'b'))
    with pytest.raises(ValueError, match=r'g\.b must be a bool, got 1'):
        check_bool('g.b', 1)
    assert check_strings('g.t', ['/a']) == ('/a',)
    with pytest.raises(ValueError, match=r'g\.t must be a list of strings'):
        check_strings('g.t', ['/a', 1])


@dataclass(frozen=True)
class _Example:
    gain: float = param(1.0, unit='N*m', lo=0.0, lo_open=True)
    limit: float = param(math.inf, unit='rad', lo=0.0, lo_open=True, inf='off')
    weights: tuple[float, float] = param((1.0, 2.0), unit='1', length=2, lo=0.0)
    mode: str = param('a', unit='', choices=('a', 'b'))
    count: int = param(3, unit='1', lo=1)

    def __post_init__(self) -> None:
        check_fields(self, 'ex')


def test_check_fields_validates_every_declared_field_and_stores_lists_as_tuples():
    ex = _Example(weights=[3, 4])
    assert ex.weights == (3.0, 4.0) and isinstance(ex.weights, tuple)
    assert _Example(limit=math.inf).limit == math.inf
    for kwargs, match in [({'gain': math.inf}, r'ex\.gain must be finite and > 0'),
                          ({'limit': 0.0}, r'ex\.limit must be > 0 \(inf: off\)'),
                          ({'weights': (1.0, -1.0)}, r'ex\.weights\[1\] must be finite and >= 0'),
                          ({'mode': 'c'}, r'ex\.mode must be one of'),
                          ({'count': 0}, r'ex\.count must be an integer >= 1')]:
        with pytest.raises(ValueError, match=match):
            _Example(**kwargs)


def test_infinite_gains_are_rejected_naming_the_field():
    # Accepted before the gains were declared (only NaN was checked).
    with pytest.raises(ConfigError, match=r'adaptive\.K\[0\] must be finite and > 0, got inf'):
        load_config(overrides=['adaptive_controller.adaptive.K=[.inf, .inf]'])
    with pytest.raises(ConfigError, match=r'agict\.k1 must be finite'):
        load_config(overrides=['trajectory_generator.agict.k1=.inf'])
    # A limit that declares what infinity means keeps accepting it.
    cfg = load_config(overrides=['adaptive_controller.safety.torque_limit=.inf'])
    assert cfg.adaptive_controller.safety.torque_limit == math.inf


@pytest.mark.parametrize('node', sorted(NODE_CONFIGS))
def test_every_config_parameter_is_declared_with_a_unit(node):
    # One definition: each leaf parameter comes from a param() declaration (kind, unit, range).
    specs = parameter_specs(NODE_CONFIGS[node]())
    undeclared = [s.name for s in specs if s.field is None]
    assert not undeclared, f'{node}: parameters without param(): {undeclared}'
    for s in specs:
        if s.kind in ('float', 'float_list', 'int'):
            assert s.unit, f'{node}.{s.name} has no unit'
        assert s.kind == s.field.kind


@pytest.mark.parametrize('node', sorted(NODE_CONFIGS))
def test_defaults_lie_inside_their_declared_ranges(node):
    # check_fields ran on construction; this guards the descriptor side: a closed ROS range
    # [lo, hi] built from the declaration must contain the default.
    for s in parameter_specs(NODE_CONFIGS[node]()):
        f = s.field
        values = s.default if s.kind == 'float_list' else [s.default]
        if s.kind in ('float', 'int', 'float_list'):
            for v in values:
                assert f.lo is None or v >= f.lo, s.name
                assert f.hi is None or v <= f.hi, s.name


def test_spec_of_a_plain_field_is_none():
    @dataclass
    class Plain:
        x: float = 1.0
    assert spec_of(dataclasses.fields(Plain)[0]) is None
