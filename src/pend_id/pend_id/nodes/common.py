"""Parameter descriptors and checks, message classes by name, diagnostics: what the pend_id nodes share."""
import importlib

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from pend_plant.ros_params import (Param, declare, describe, nonempty, number_in, one_of,  # noqa: F401
                                   refusal, set_result, validate)

__all__ = ['Param', 'declare', 'describe', 'nonempty', 'number_in', 'one_of', 'refusal', 'set_result',
           'validate', 'log_at', 'message_class', 'offered_qos', 'other_publishers', 'reply', 'stamp_ns',
           'status']

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN, 'error': DiagnosticStatus.ERROR}


def offered_qos(node, topic):
    """The QoS the first publisher of ``topic`` offers, as :func:`pend_id.data.bagfile.qos_dict`, or None."""
    from ..data.bagfile import qos_dict
    for info in node.get_publishers_info_by_topic(topic):
        q = info.qos_profile
        return qos_dict(q.history.name.lower(), q.depth, q.reliability.name.lower(), q.durability.name.lower())
    return None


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


def log_at(logger, level, text):
    """Log ``text`` at 'ok' (info) | 'warn' | 'error'. One call site per severity: rclpy refuses to
    log from one call site at two severities."""
    if level == 'error':
        logger.error(text)
    elif level == 'warn':
        logger.warn(text)
    else:
        logger.info(text)


def other_publishers(node, topic):
    """The nodes other than ``node`` that publish ``topic`` (fully qualified names)."""
    me = (node.get_name(), node.get_namespace())
    return [f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in node.get_publishers_info_by_topic(topic)
            if (i.node_name, i.node_namespace) != me]


def reply(response, ok, message):
    """Fill a std_srvs/Trigger response: ``success``, ``message``."""
    response.success, response.message = ok, message
    return response


def stamp_ns(stamp):
    """A builtin_interfaces/Time as integer ns."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
