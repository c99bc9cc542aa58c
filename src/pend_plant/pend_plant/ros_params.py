"""Declaring node parameters from a :mod:`pend_plant.params` table: the one helper every pend node uses.

:func:`declare` declares a table's parameters with descriptors (description, range, read-only) and
refuses start-up values its checks refuse; :func:`set_result` is the reply of an
``on_set_parameters`` callback (refused with the reason, or accepted).
"""
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from .params import Param, integer_in, nonempty, number_in, one_of, refusal, validate

__all__ = ['Param', 'declare', 'describe', 'integer_in', 'nonempty', 'number_in', 'one_of', 'refusal', 'set_result', 'validate']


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


def set_result(reason):
    """The reply of an on_set_parameters callback: refused with ``reason``, or accepted if None."""
    return SetParametersResult(successful=reason is None, reason=reason or '')
