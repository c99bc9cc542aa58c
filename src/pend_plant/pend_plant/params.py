"""Parameter tables and checks, without ROS: what a node's parameters are and which values are refused.

A node describes its parameters in a table ``{name: Param(default, text, check, lo, hi)}``;
:mod:`pend_plant.ros_params` declares such a table on a node. Checks are plain functions
``value -> reason or None`` (:func:`number_in`, :func:`integer_in`, :func:`one_of`, :func:`nonempty`); :func:`refusal`
returns the first reason a set of values is refused (``None`` if all are fine).
"""
import math
from dataclasses import dataclass
from typing import Any, Callable, Optional


@dataclass(frozen=True)
class Param:
    """One parameter: default value, description (with its unit), check, optional range, read-only."""

    default: Any
    text: str
    check: Optional[Callable[[Any], Optional[str]]] = None
    lo: Optional[float] = None
    hi: Optional[float] = None
    read_only: bool = False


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


def integer_in(lo, hi, unit=''):
    """A check: an integer (not a bool) in [lo, hi]."""
    def check(v):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            return f'must be an integer within [{lo}, {hi}] {unit}, got {v!r}'.rstrip()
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
