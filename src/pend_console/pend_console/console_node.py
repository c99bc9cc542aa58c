"""``console``: the operator console, a web page served by a node (see docs/console.md).

Subscribes ``joint_states``, ``pwm_applied``, ``pwm_cmd``, ``setpoint``, ``/diagnostics``,
``/parameter_events``; publishes ``setpoint`` and ``cart_goto`` (std_msgs/Float64, m) when the
commanding page asks. Calls the services of the running plant, controller and identifier, found
by name in the graph. The console commands nothing by itself: a page that disappears stops
nothing, the controllers' and the bridge's watchdogs keep the motor safe.
"""
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pend_plant import ros_run
from pend_plant.ros_params import describe

from .core import CommandError, State
from .graph import Graph, _jsonable, act
from .overlay import overlay_loop
from .web import WebServer


def _desc(text, lo=None, hi=None, integer=False, read_only=True):
    """The console's parameters are read-only unless said otherwise (one helper: describe)."""
    return describe(text, lo=lo, hi=hi, integer=integer, read_only=read_only)


PARAMS = [
    ('port', 8080, _desc('TCP port of the page (0: any free port, logged)', 0, 65535, True)),
    ('bind', '127.0.0.1', _desc('address to serve on; another than loopback only when asked')),
    ('rate_hz', 25.0, _desc('updates sent to the pages per second', 20.0, 60.0)),
    ('window_s', 30.0, _desc('span of the live plots, s', 5.0, 120.0)),
    ('plants', ['plant_sim', 'serial_bridge'], _desc('plant node names, first running wins')),
    ('controllers', ['cascade_pidf', 'lqr', 'smc'], _desc('controller node names')),
    ('identifier', 'identifier', _desc('identifier node name')),
    ('model', '', _desc('model drawn over the plant at start ("" none; the page changes it)',
                        read_only=False)),
    ('prediction_period', 3.0, _desc('s between model overlay updates', 0.5, 60.0)),
    ('prediction_span', 6.0, _desc('s of the latest samples the overlay predicts', 1.0, 30.0))]
"""(name, default, descriptor) of the console's parameters (config/console.yaml lists them)."""


class Console(Node):
    def __init__(self):
        super().__init__('console')
        p = {n: self.declare_parameter(n, v, d).value for n, v, d in PARAMS}
        self.p = p
        self.state = State(p['window_s'])
        self.state.overlay['model'] = p['model']
        self.graph = Graph(self, p['plants'], p['controllers'], p['identifier'])
        self._pub_sp = self.create_publisher(Float64, 'setpoint', 10)
        self._pub_goto = self.create_publisher(Float64, 'cart_goto', 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, 100)
        self.create_subscription(Float64, 'pwm_applied', lambda m: self._on_u(m, True), 100)
        self.create_subscription(Float64, 'pwm_cmd', lambda m: self._on_u(m, False), 100)
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_param_event, 50)
        self.web = WebServer(self.state, lambda client, op, a: act(self.state, self.graph, self._publish, op, a),
                             p['bind'], p['port'], p['rate_hz'])
        port = self.web.start()
        self.create_timer(1.0, self._refresh)
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'))
        self.web.submit(overlay_loop(self.state, self.web, self._pool, p['prediction_period'],
                                     p['prediction_span']))
        self.get_logger().info(f'console at http://{p["bind"]}:{port}/')

    # --- topics --------------------------------------------------------------------------
    def _on_state(self, msg):
        try:
            i, j = msg.name.index('cart'), msg.name.index('pole')
            x, th = msg.position[i], msg.position[j]
        except (ValueError, IndexError):
            return
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.state.lock:
            self.state.samples.add(t, x, th, time.monotonic())

    def _on_u(self, msg, applied):
        with self.state.lock:
            self.state.samples.command(msg.data, applied, time.monotonic())

    def _on_setpoint(self, msg):
        with self.state.lock:
            self.state.setpoint = msg.data

    def _on_diag(self, msg):
        with self.state.lock:
            for s in msg.status:
                self.state.diagnostic(s.name, s.level, s.message, {kv.key: kv.value for kv in s.values})

    def _on_param_event(self, msg):
        node = msg.node.rsplit('/', 1)[-1]
        with self.state.lock:
            params = self.state.params.get(node)
            for prm in (msg.new_parameters + msg.changed_parameters) if params else ():
                if prm.name in params:
                    params[prm.name]['value'] = _jsonable(parameter_value_to_python(prm.value))

    def _publish(self, topic, value):
        (self._pub_sp if topic == 'setpoint' else self._pub_goto).publish(Float64(data=value))

    def _refresh(self):
        plant, controllers, identifier, new = self.graph.refresh()
        with self.state.lock:
            self.state.set_graph(plant, controllers, identifier)
        for name in new:
            if name != identifier:
                self.web.submit(self._describe(name))

    async def _describe(self, name):
        try:
            params = await self.graph.describe(name)
        except CommandError as err:          # not answering yet: the next refresh retries
            self.get_logger().debug(f'parameters of {name}: {err}')
            self.graph.services.pop(name, None)
            return
        with self.state.lock:
            self.state.params[name] = params

    def close(self):
        self.web.stop()
        self._pool.shutdown(wait=False, cancel_futures=True)


def main(args=None):
    # ros_run's default, the events executor, matters most here: the console hears joint_states,
    # pwm_applied and pwm_cmd at 100 Hz each (bench/console.py)
    ros_run.run(Console, lambda node: node.close(), args=args, name='console')


if __name__ == '__main__':
    main()
