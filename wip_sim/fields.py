"""Declared parameters: ranges and units as dataclass field metadata, and the validation rules.

A configuration dataclass declares each leaf field once with :func:`param`::

    M: float = param(15.0, unit='kg', lo=0.0, lo_open=True)

and validates every declared field in ``__post_init__`` with ``check_fields(self, 'vehicle')``.
The same metadata (:class:`FieldSpec`, read with :func:`spec_of`) gives the ROS
``ParameterDescriptor`` ranges (:mod:`wip_control.ros.params`), so the admissible values of a
parameter are written in one place. Rules that relate several fields (equal lengths, ``tf >
t0``) stay hand-written in ``__post_init__``, using the same helpers (:func:`check_number`,
:func:`check_numbers`, ...).

Rules, for a field of each kind (the kind is that of the default, or ``kind=``):

* ``float``: a number (not a bool), never NaN, finite unless ``inf`` says what infinity means
  (``inf='off'``: the limit is switched off), inside ``[lo, hi]`` (``lo_open``/``hi_open``
  exclude the bound).
* ``int``: an integer (not a bool) inside ``[lo, hi]``.
* ``float_list``: a list of such numbers, ``length`` long (or at least ``min_length``); stored
  as a tuple of floats.
* ``str``: one of ``choices`` when given; ``str_list``: a list of strings.
* ``bool``: a bool.

Every failure raises ``ValueError`` whose message starts with the field's dotted name
(``vehicle.M must be finite and > 0, got -1.0``). This module is pure: no ROS, no numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass
import math
from typing import Any

#: Key of the :class:`FieldSpec` in ``dataclasses.Field.metadata``.
METADATA_KEY = 'wip_param'
KINDS = ('float', 'int', 'bool', 'str', 'float_list', 'str_list')
HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class FieldSpec:
    """What a parameter field admits and the unit of its value.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    unit : str
        SI unit of the value (``'1'``: dimensionless; ``''``: not a quantity, e.g. a name).
    lo, hi : float or int or None
        Bounds (None: unbounded on that side).
    lo_open, hi_open : bool
        Exclude the bound itself.
    inf : str or None
        Infinity is admitted and means this (``'off'``, ``'none'``); None: finite only.
    length : int or None
        Exact length of a list.
    min_length : int
        Smallest length of a list.
    choices : tuple of str
        Admitted values of a string (empty: any).
    doc : str
        Description (empty: the numpydoc ``Parameters`` entry of the dataclass is used).
    """

    kind: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    inf: str | None = None
    length: int | None = None
    min_length: int = 0
    choices: tuple[str, ...] = ()
    doc: str = ''

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'FieldSpec.kind must be one of {KINDS}, got {self.kind!r}')
        if self.lo is not None and self.hi is not None and self.lo > self.hi:
            raise ValueError(f'FieldSpec: lo {self.lo!r} > hi {self.hi!r}')

    @property
    def bounds(self) -> dict[str, Any]:
        """The range keywords of :func:`check_number` / :func:`check_int`."""
        return {'lo': self.lo, 'hi': self.hi, 'lo_open': self.lo_open, 'hi_open': self.hi_open}

    def rule(self) -> str:
        """The admissible values in words (``'finite and > 0'``), for messages and tools."""
        return _rule(self.lo, self.hi, self.lo_open, self.hi_open,
                     finite=self.inf is None and self.kind in ('float', 'float_list'),
                     inf=self.inf)


def _kind_of(default: Any) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'int'
    if isinstance(default, float):
        return 'float'
    if isinstance(default, str):
        return 'str'
    if isinstance(default, tuple) and default and all(isinstance(v, str) for v in default):
        return 'str_list'
    if isinstance(default, tuple):
        return 'float_list'
    raise TypeError(f'param: unsupported default {default!r} (use a tuple for a list)')


def param(default: Any, *, unit: str, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False, hi_open: bool = False, inf: str | None = None,
          length: int | None = None, min_length: int = 0, choices: Sequence[str] = (),
          kind: str | None = None, doc: str = '') -> Any:
    """A dataclass field with default ``default`` and a :class:`FieldSpec` as metadata.

    ``kind`` is inferred from ``default`` (a tuple of numbers is a ``float_list``); give it for
    an empty tuple of strings (``kind='str_list'``). See :class:`FieldSpec` for the rest.
    """
    spec = FieldSpec(kind=kind or _kind_of(default), unit=unit, lo=lo, hi=hi, lo_open=lo_open,
                     hi_open=hi_open, inf=inf, length=length, min_length=min_length,
                     choices=tuple(choices), doc=doc)
    return dataclasses.field(default=default, metadata={METADATA_KEY: spec})


def spec_of(f: dataclasses.Field) -> FieldSpec | None:
    """The :class:`FieldSpec` of a dataclass field declared with :func:`param` (else None)."""
    return f.metadata.get(METADATA_KEY)


def _fmt(x: float) -> str:
    if x == HALF_PI:
        return 'pi/2'
    if x == -HALF_PI:
        return '-pi/2'
    return f'{x:g}'


def _rule(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool, *,
          finite: bool, inf: str | None = None) -> str:
    if lo is not None and hi is not None:
        rng = f'in {"(" if lo_open else "["}{_fmt(lo)}, {_fmt(hi)}{")" if hi_open else "]"}'
    elif lo is not None:
        rng = f'{">" if lo_open else ">="} {_fmt(lo)}'
    elif hi is not None:
        rng = f'{"<" if hi_open else "<="} {_fmt(hi)}'
    else:
        rng = ''
    if finite:
        text = f'finite and {rng}' if rng else 'finite'
    else:
        text = rng or 'a number'
    return text + (f' (inf: {inf})' if inf else '')


def _outside(v: float, lo: float | None, hi: float | None, lo_open: bool,
             hi_open: bool) -> bool:
    return ((lo is not None and (v < lo or (lo_open and v == lo)))
            or (hi is not None and (v > hi or (hi_open and v == hi))))


def check_number(name: str, value: object, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False, inf: str | None = None) -> float:
    """``value`` as a float if it is a number inside the range, else ``ValueError`` naming it.

    NaN is never admitted; infinity only when ``inf`` says what it means.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    v = float(value)
    bad = math.isnan(v) or (inf is None and math.isinf(v))
    if bad or _outside(v, lo, hi, lo_open, hi_open):
        raise ValueError(f'{name} must be '
                         f'{_rule(lo, hi, lo_open, hi_open, finite=inf is None, inf=inf)}, '
                         f'got {value!r}')
    return v


def check_int(name: str, value: object, *, lo: int | None = None, hi: int | None = None,
              lo_open: bool = False, hi_open: bool = False) -> int:
    """``value`` if it is an integer (not a bool) inside the range, else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int) or \
            _outside(value, lo, hi, lo_open, hi_open):
        rule = _rule(lo, hi, lo_open, hi_open, finite=False)
        raise ValueError(f'{name} must be an integer'
                         f'{"" if rule == "a number" else " " + rule}, got {value!r}')
    return value


def check_numbers(name: str, value: object, *, length: int | None = None, min_length: int = 0,
                  lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                  hi_open: bool = False, inf: str | None = None) -> tuple[float, ...]:
    """``value`` as a tuple of floats, each checked by :func:`check_number` (``name[i]``)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or \
            (length is not None and len(value) != length) or len(value) < min_length:
        if length is not None:
            what = f'a list of {length} numbers'
        else:
            what = 'a non-empty list of numbers' if min_length == 1 else 'a list of numbers'
            if min_length > 1:
                what = f'a list of at least {min_length} numbers'
        raise ValueError(f'{name} must be {what}, got {value!r}')
    return tuple(check_number(f'{name}[{i}]', v, lo=lo, hi=hi, lo_open=lo_open,
                              hi_open=hi_open, inf=inf) for i, v in enumerate(value))


def check_choice(name: str, value: object, choices: Sequence[str]) -> str:
    """``value`` if it is one of ``choices``, else ``ValueError`` naming the field."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f'{name} must be one of {tuple(choices)}, got {value!r}')
    return value


def check_bool(name: str, value: object) -> bool:
    """``value`` if it is a bool, else ``ValueError`` naming the field."""
    if not isinstance(value, bool):
        raise ValueError(f'{name} must be a bool, got {value!r}')
    return value


def check_str(name: str, value: object) -> str:
    """``value`` if it is a string, else ``ValueError`` naming the field."""
    if not isinstance(value, str):
        raise ValueError(f'{name} must be a string, got {value!r}')
    return value


def check_strings(name: str, value: object) -> tuple[str, ...]:
    """``value`` as a tuple of strings, else ``ValueError`` naming the field."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or \
            not all(isinstance(v, str) for v in value):
        raise ValueError(f'{name} must be a list of strings, got {value!r}')
    return tuple(value)


def check_value(name: str, value: object, spec: FieldSpec) -> Any:
    """``value`` checked (and normalised: lists become tuples) against ``spec``."""
    if spec.kind == 'float':
        check_number(name, value, inf=spec.inf, **spec.bounds)
        return value  # scalars keep their type (an int stays an int)
    if spec.kind == 'int':
        return check_int(name, value, **spec.bounds)
    if spec.kind == 'float_list':
        return check_numbers(name, value, length=spec.length, min_length=spec.min_length,
                             inf=spec.inf, **spec.bounds)
    if spec.kind == 'bool':
        return check_bool(name, value)
    if spec.kind == 'str_list':
        return check_strings(name, value)
    if spec.choices:
        return check_choice(name, value, spec.choices)
    return check_str(name, value)


def check_fields(obj: Any, group: str) -> None:
    """Check every field of dataclass instance ``obj`` declared with :func:`param`.

    Call from ``__post_init__``; ``group`` is the dotted prefix of the messages (``'vehicle'``
    names ``vehicle.M``). Lists are stored back as tuples of floats (or strings), also in a
    frozen dataclass.
    """
    for f in dataclasses.fields(obj):
        spec = spec_of(f)
        if spec is None:
            continue
        name = f'{group}.{f.name}' if group else f.name
        value = getattr(obj, f.name)
        checked = check_value(name, value, spec)
        if checked is not value:
            object.__setattr__(obj, f.name, checked)
