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

from pend_plant.model import load_model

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
        deadline = asyncio.get_running_loop().time() + 3.0
        while True:    # a node just started: its services show up at the next graph refresh
            service = pick_service(self.services.get(node, ()), leaf) if node else None
            client = self.clients.get(service)
            if not node or (client is not None and client.service_is_ready()) or \
                    asyncio.get_running_loop().time() > deadline:
                break
            await asyncio.sleep(0.1)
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


async def act(s, g, publish, op, a):
    """Do the checked request ``op`` (args ``a``) of the commanding page in the graph: (ok, message).
    ``s``: the State, ``g``: the Graph, ``publish(topic, value)`` for setpoint / cart_goto."""
    with s.lock:
        ctrl, plant, ident = s.controller, s.graph['plant'], s.graph['identifier']
        limits = s.params.get(ctrl, {})
    if op == 'select_controller':
        with s.lock:
            s.chosen = a['node']
        return True, f'controller {a["node"]} selected'
    if op in ('enable', 'reset'):
        req = SetBool.Request(data=a['on']) if op == 'enable' else Trigger.Request()
        return await g.call(ctrl, op, req)
    if op in ('setpoint', 'goto'):
        lo, hi = (limits.get(k, {}).get('value') for k in ('cart_min', 'cart_max'))
        if op == 'setpoint' and lo is not None and not lo <= a['x'] <= hi:
            return False, f'refused setpoint {a["x"]:.4f} m: outside [{lo:.4f}, {hi:.4f}] m ({ctrl})'
        if op == 'goto' and plant != 'serial_bridge':
            return False, 'go-to is the firmware\'s POSX: it needs serial_bridge'
        publish('setpoint' if op == 'setpoint' else 'cart_goto', a['x'])
        return True, f'{op} {a["x"]:.4f} m'
    if op == 'param':
        if a['node'] not in (ctrl, plant):
            return False, f'{a["node"]} is not the running controller or plant'
        return await g.set_param(a['node'], a['name'], a['value'])
    if op == 'plant_reset':
        return await g.call(plant, 'reset', Trigger.Request())
    if op in ('reference', 'arm', 'onboard'):
        leaf = {'arm': 'enable', 'onboard': 'onboard_control'}.get(op, op)
        req = Trigger.Request() if op == 'reference' else SetBool.Request(data=a['on'])
        return await g.call(plant if plant == 'serial_bridge' else None, leaf, req)
    if op in ('fan', 'onboard_gains'):
        name, value = ('fan_pct', a['pct']) if op == 'fan' else ('gains', a['gains'])
        return await g.set_param(plant if plant == 'serial_bridge' else None, name, value)
    if op.startswith('id_'):
        ok, msg = await g.call(ident, op[3:], Trigger.Request(), 900.0 if op == 'id_diagnose' else 10.0)
        with s.lock:
            s.identifier['message'] = msg
            if op == 'id_start' and ok and msg.startswith('recording to '):
                s.identifier['bag'] = msg[len('recording to '):]
        return ok, msg
    if op == 'model':
        return set_model(s, a['name'])
    return False, f'unhandled request {op}'


def set_model(state, name):
    """Draw model ``name`` ("" none) over the plant, once it loads."""
    if name:
        try:
            load_model(name)
        except Exception as err:
            return False, f'model {name!r}: {err}'
    with state.lock:
        state.overlay = {'model': name, 'fit_pct': None,
                         'message': 'waiting for data' if name else 'no model selected'}
    return True, f'model {name or "(none)"} drawn over the plant'


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, (list, tuple)) or hasattr(v, 'tolist'):
        return [_jsonable(a) for a in list(v)]
    return v


__all__ = ['Graph', 'SERVICES', 'act', 'set_model', 'wait']
