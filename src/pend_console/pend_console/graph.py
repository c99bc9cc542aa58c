"""The console's view of the ROS graph: which plant, controllers and identifier run, their
services found by name, their parameters read and set. Used by the node; calls are made from
the web thread's asyncio loop and completed by the node's executor.

Services are found from each node's own list (``get_service_names_and_types_by_node``) by their
last name component, so ``/plant_sim/reset`` and a global ``/reset`` are both found
(:func:`pend_console.core.pick_service`).
"""
import asyncio
import math

from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import SetBool, Trigger

from .core import CommandError, pick_service

SERVICES = {'enable': SetBool, 'reset': Trigger, 'reference': Trigger, 'onboard_control': SetBool,
            'start': Trigger, 'stop': Trigger, 'diagnose': Trigger}
"""The services the console calls, by last name component, and their types."""


async def wait(future, timeout):
    """Await an rclpy Future from an asyncio loop (the executor thread completes it)."""
    loop = asyncio.get_running_loop()
    done = loop.create_future()

    def finished(f):
        loop.call_soon_threadsafe(lambda: done.done() or done.set_result(f.result()))
    future.add_done_callback(finished)
    try:
        return await asyncio.wait_for(done, timeout)
    except asyncio.TimeoutError:
        future.cancel()
        raise CommandError(f'no answer within {timeout:g} s') from None


class Graph:
    """Roles found among the running nodes: ``plant`` (the first of ``plants`` running),
    ``controllers`` (those of ``controllers`` running), ``identifier``."""

    def __init__(self, node, plants, controllers, identifier):
        self.node = node
        self.roles = (tuple(plants), tuple(controllers), identifier)
        self.services = {}          # node name -> [service names]
        self.clients = {}           # service name -> client (made in the executor thread)
        self.params = {}            # node name -> AsyncParameterClient

    def refresh(self):
        """Call from the executor: (plant, controllers, identifier, newly seen nodes)."""
        plants, controllers, identifier = self.roles
        running = {n: ns for n, ns in self.node.get_node_names_and_namespaces()}
        wanted = [n for n in (*plants, *controllers, identifier) if n in running]
        new = [n for n in wanted if n not in self.services]
        for name in wanted:
            names = [s for s, _ in self.node.get_service_names_and_types_by_node(name, running[name])]
            self.services[name] = names
            for leaf, srv in SERVICES.items():
                service = pick_service(names, leaf)
                if service and service not in self.clients:
                    self.clients[service] = self.node.create_client(srv, service)
            if name not in self.params:
                self.params[name] = AsyncParameterClient(self.node, f'{running[name].rstrip("/")}/{name}')
        for gone in [n for n in self.services if n not in running]:
            del self.services[gone]
        plant = next((p for p in plants if p in running), None)
        return plant, [c for c in controllers if c in running], \
            identifier if identifier in running else None, new

    async def call(self, node, leaf, request, timeout=10.0):
        """Call ``leaf`` (e.g. 'enable') of ``node``: (success, message)."""
        service = pick_service(self.services.get(node, ()), leaf) if node else None
        client = self.clients.get(service)
        if client is None or not client.service_is_ready():
            raise CommandError(f'{node or "no node"} offers no {leaf} service (running nodes: '
                               f'{", ".join(self.services) or "none found"})')
        res = await wait(client.call_async(request), timeout)
        return bool(res.success), res.message

    async def describe(self, node, timeout=5.0):
        """{name: {value, lo, hi, description, type, read_only}} of the node's parameters."""
        pc = self.params[node]
        if not pc.services_are_ready():
            raise CommandError('parameter services not discovered yet')
        names = (await wait(pc.list_parameters(), timeout)).result.names
        names = [n for n in names if n not in ('use_sim_time', 'start_type_description_service')]
        descs = (await wait(pc.describe_parameters(names), timeout)).descriptors
        values = (await wait(pc.get_parameters(names), timeout)).values
        out = {}
        for name, d, v in zip(names, descs, values):
            rng = d.floating_point_range or d.integer_range
            out[name] = {'value': _jsonable(parameter_value_to_python(v)),
                         'lo': rng[0].from_value if rng else None, 'hi': rng[0].to_value if rng else None,
                         'description': d.description, 'read_only': bool(d.read_only),
                         'type': {ParameterType.PARAMETER_DOUBLE: 'double',
                                  ParameterType.PARAMETER_INTEGER: 'integer',
                                  ParameterType.PARAMETER_BOOL: 'bool',
                                  ParameterType.PARAMETER_STRING: 'string'}.get(v.type, 'array')}
        return out

    async def set_param(self, node, name, value, timeout=5.0):
        """Set one parameter through the node's own set_parameters: (accepted, reason)."""
        pc = self.params.get(node)
        if pc is None or not pc.services_are_ready():
            raise CommandError(f'{node or "no such node"} is not running (or not reachable yet)')
        res = await wait(pc.set_parameters([Parameter(name, value=value)]), timeout)
        r = res.results[0]
        return bool(r.successful), r.reason or f'{name} = {value}'


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, (list, tuple)) or hasattr(v, 'tolist'):
        return [_jsonable(a) for a in list(v)]
    return v


__all__ = ['Graph', 'SERVICES', 'wait']
