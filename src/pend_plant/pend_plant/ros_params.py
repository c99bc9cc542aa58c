"""Declaring and checking node parameters: the one helper every pend node uses (ROS, not the core).

A node describes its parameters in a table ``{name: Param(default, text, check, lo, hi)}``:
:func:`declare` declares them all with a descriptor (description, range, read-only) and
:func:`refusal` returns the first reason a set of values is refused (``None`` if all are fine),
which :func:`set_result` turns into the reply of an ``on_set_parameters`` callback. Checks are
plain functions ``value -> reason or None`` (:func:`number_in`, :func:`one_of`, :func:`nonempty`).
"""
import math
from dataclasses import dataclass
from typing import Any, Callable, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult


@dataclass(frozen=True)
class Param:
    """One parameter: default value, description (with its unit), check, optional range, read-only."""

    default: Any
    text: str
    check: Optional[Callable[[Any], Optional[str]]] = None
    lo: Optional[float] = None
    hi: Optional[float] = None
    read_only: bool = False


def describe(text, *, lo=None, hi=None, integer=False, read_only=False, choices=None):
    """A ParameterDescriptor with a description, an optional [lo, hi] range, choices in the text."""
    d = ParameterDescriptor(description=text, read_only=read_only)
    if choices:
        d.additional_constraints = 'one of: ' + ', '.join(choices)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare(node, table):
    """Declare every parameter of ``table`` ({name: Param}) on ``node``; returns {name: value}.

    Raises ``ValueError`` with the reason if the start-up values (from ``--ros-args -p`` or a YAML
    parameter file) are refused by the table's checks."""
    for name, p in table.items():
        integer = isinstance(p.default, int) and not isinstance(p.default, bool)
        node.declare_parameter(name, p.default, describe(p.text, lo=p.lo, hi=p.hi, integer=integer,
                                                         read_only=p.read_only))
    values = {name: node.get_parameter(name).value for name in table}
    reason = refusal(table, values)
    if reason:
        raise ValueError(reason)
    return values


def refusal(table, values):
    """The first problem of ``values`` ({name: value}) against ``table``'s checks, or None."""
    for name, value in values.items():
        p = table.get(name)
        check = getattr(p, 'check', p) if p is not None else None
        reason = check(value) if callable(check) else None
        if reason:
            return f'parameter {name} {reason}'
    return None


validate = refusal
"""The name the pend_id nodes used for :func:`refusal` (a table of plain checks works too)."""


def number_in(lo, hi, unit='', *, open_low=False):
    """A check: a finite number in [lo, hi] (or (lo, hi] with ``open_low``)."""
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f'must be a finite number, got {v!r}'
        if (v <= lo if open_low else v < lo) or v > hi:
            return f'must be in {"(" if open_low else "["}{lo:g}, {hi:g}] {unit}, got {v:g}'.rstrip()
        return None
    return check


def one_of(*choices):
    """A check: one of the given strings."""
    def check(v):
        return None if v in choices else f'must be one of {", ".join(choices)}, got {v!r}'
    return check


def nonempty(v):
    """A check: a non-empty string."""
    return None if isinstance(v, str) and v.strip() else 'must be a non-empty string'


def set_result(reason):
    """The reply of an on_set_parameters callback: refused with ``reason``, or accepted if None."""
    return SetParametersResult(successful=reason is None, reason=reason or '')
