"""Parameter descriptors and checks, message classes by name, diagnostics: what the pend_id nodes share."""
import importlib
import math

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN, 'error': DiagnosticStatus.ERROR}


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
    def check(v):
        return None if v in choices else f'must be one of {", ".join(choices)}, got {v!r}'
    return check


def validate(rules, values):
    """The first problem of ``values`` ({name: value}) against ``rules`` ({name: check}), or None."""
    for name, value in values.items():
        check = rules.get(name)
        reason = check(value) if check else None
        if reason:
            return f'parameter {name} {reason}'
    return None


def set_result(reason):
    return SetParametersResult(successful=reason is None, reason=reason or '')


def message_class(type_name):
    """The rclpy message class of ``pkg/msg/Name`` (the form of get_topic_names_and_types and bags)."""
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'bad message type name {type_name!r}: expected pkg/msg/Name')
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    return getattr(module, parts[2])


def status(name, level, message, values=None):
    """A DiagnosticStatus (level 'ok' | 'warn' | 'error') with key-values as strings."""
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id='pend',
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()])
