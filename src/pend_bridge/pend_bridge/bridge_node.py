"""``serial_bridge``: the real plant (its Arduino Due firmware, protocol v2) as ROS 2 topics.

Publishes ``joint_states`` (sensor_msgs/JointState: ``cart`` m / m/s / effort N, ``pole`` rad /
rad/s; one message per INFO frame, stamped with the firmware's sample time ``t_ms`` mapped onto
the host clock (:class:`pend_bridge.kinematics.FirmwareClock`), velocities by backward difference
over ``t_ms``, the cart effort the nominal force of the PWM the firmware applies, as ``plant_sim``
reports it), ``pwm_applied`` (std_msgs/Float64, that PWM in %) and ``/diagnostics`` (link state,
frame and error counters per reason, host latency, firmware flags) at 2 Hz and on every event.
Subscribes ``pwm_cmd`` (std_msgs/Float64, % PWM -> ``<PWM#..>``), ``setpoint`` (std_msgs/Float64,
m -> ``<SPX#..>`` for the on-board controller) and ``cart_goto`` (std_msgs/Float64, m ->
``<POSX#..>``). Services: ``~/reference`` (std_srvs/Trigger: ``<SETX>`` + ``<SET0>``),
``~/enable`` (std_srvs/SetBool: ``<START>`` / ``<PWM#0>`` + ``<STOP>``), ``~/onboard_control``
(std_srvs/SetBool: ``<CTRL#..>``), ``~/reset`` (std_srvs/Trigger: ``<RESET>``, clears a trip);
each waits for the firmware's flags to confirm, in a thread of its own
(:mod:`pend_plant.deferred_service`), while ``pwm_cmd`` goes on being forwarded.

Safety (:mod:`pend_bridge.safety`): the node starts disarmed (``<STOP>`` on connect); ``auto_enable``
arms once, on the first connection, never after a trip. Sensor loss, link loss, leaving the
operating limits, a non-finite ``pwm_cmd`` or two ``pwm_cmd`` publishers send PWM 0 + STOP and
latch a trip until ``~/reset``; ``command_timeout`` s without ``pwm_cmd`` sends PWM 0; after enable
the first command must be 0; commands are clamped to ``u_max`` (70 %). ``<HB>`` every 0.1 s keeps
the firmware's host watchdog fed: if this node dies, the firmware stops every motion. Shutdown
(SIGINT, SIGTERM) sends PWM 0 + STOP. Without a port, or while the port cannot be opened, the
node keeps retrying every ``reconnect_period`` s and reports the reason as ERROR on /diagnostics.
The logic lives in :class:`pend_bridge.bridge.Bridge` (no ROS); this node maps it onto topics,
services and parameters. See docs/bridge.md.
"""
import math
import threading
import time
from array import array

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_plant import ros_run
from pend_plant.deferred_service import create_deferred_service
from pend_plant.model import load_model
from pend_plant.ros_params import declare, set_result

from .bridge import ERROR, LIVE, OK, PARAMS, Bridge, check_param

LEVELS = {OK: DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}
DIAG_WAIT_S = 0.02
"""s: pwm_cmd counts as flowing if one came this recently; the periodic diagnostics then wait for
the next one (at most this long, else the watchdog sends them)."""


class SerialBridge(Node):
    def __init__(self):
        super().__init__('serial_bridge')
        values = declare(self, PARAMS)
        actuator = load_model(values['model']).actuator
        p = {name: check_param(name, values[name]) for name in LIVE}
        self._pub_js = self.create_publisher(JointState, 'joint_states', 100)  # slow readers catch up
        self._pub_pwm = self.create_publisher(Float64, 'pwm_applied', 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # one message of each, refilled per INFO (publish copies it out at once; only the reader
        # thread publishes them): this is the control cycle's path, and a message built anew,
        # lists checked element by element by its setters, cost more than its publish
        self._js = JointState(name=['cart', 'pole'])
        self._pwm_msg = Float64()
        self.core = Bridge(p, force_per_pct=actuator.gain, sat_pct=actuator.saturation,
                           log=self.get_logger(), on_state=self._publish_state,
                           on_event=self._publish_diagnostics,
                           auto_enable=values['auto_enable'],
                           follow_host_clock=values['follow_host_clock'],
                           host_time=lambda: self.get_clock().now().nanoseconds * 1e-9)
        self._last_diag_key = None
        self.failure = None        # an exception a service's work raised: ends the node (main)
        self._last_cmd = -math.inf     # monotonic s of the last pwm_cmd
        self._diag_due = False         # the 2 Hz diagnostics wait for the next pwm_cmd (see _diag_tick)
        self.create_subscription(Float64, 'pwm_cmd', self._on_pwm_cmd, 10)
        self.create_subscription(Float64, 'setpoint', lambda m: self.core.setpoint(m.data), 10)
        self.create_subscription(Float64, 'cart_goto', lambda m: self.core.goto(m.data), 10)
        one_at_a_time = threading.Lock()   # each waits for the firmware, in a thread of its own
        for srv, name, call in ((Trigger, 'reference', lambda r: self.core.reference()),
                                (SetBool, 'enable', lambda r: self.core.enable(r.data)),
                                (SetBool, 'onboard_control', lambda r: self.core.onboard(r.data)),
                                (Trigger, 'reset', lambda r: self.core.reset())):
            create_deferred_service(self, srv, f'~/{name}', self._service(name, call), one_at_a_time)
        self.add_on_set_parameters_callback(self._on_params)
        self.create_timer(0.01, self._watchdog)
        self.create_timer(0.5, self._diag_tick)
        self.core.start()

    def _publish_state(self, reading, stamp, effort):
        msg = self._js
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
        msg.position = array('d', (reading.x, reading.theta))
        msg.velocity = array('d', (reading.xdot, reading.thetadot))
        msg.effort = array('d', (effort, 0.0))
        self._pub_js.publish(msg)
        self._pwm_msg.data = reading.pwm_pct
        self._pub_pwm.publish(self._pwm_msg)

    def _on_pwm_cmd(self, msg):
        self.core.command(msg.data)
        self._last_cmd = time.monotonic()
        if self._diag_due:           # the PWM frame is out: the next one is a period away
            self._publish_diagnostics()

    def _diag_tick(self):
        # Building and publishing /diagnostics takes ~0.1 ms of this thread (35 values), at a
        # phase of its own: landing on a pwm_cmd it delayed that PWM frame (bench/bridge_latency.py,
        # once every 50 periods: the p99). While commands flow it waits for the next one, just
        # forwarded; otherwise, or when it waited a whole tick, it goes out now.
        if self._diag_due or time.monotonic() - self._last_cmd > DIAG_WAIT_S:
            self._publish_diagnostics()
        else:
            self._diag_due = True

    def _service(self, name, call):
        def work(request, response):
            try:
                response.success, response.message = call(request)
            except Exception as exc:    # noqa: BLE001 - a bug: answered, then the node ends (main)
                self.get_logger().fatal(f'~/{name} raised: {exc!r}')
                response.success, response.message = False, f'{name} failed: {exc!r}; node stopping'
                self.failure = exc
            self.get_logger().info(response.message)
            self._publish_diagnostics()
            return response
        return work

    def _on_params(self, params):
        values = {p.name: p.value for p in params if p.name not in ('auto_enable', 'use_sim_time')}
        reason = self.core.set_params(values)
        return set_result(reason)

    def _watchdog(self):
        self.core.watchdog(self.count_publishers('pwm_cmd'))
        if self.core.status() != self._last_diag_key or (
                self._diag_due and time.monotonic() - self._last_cmd > DIAG_WAIT_S):
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        self._diag_due = False
        level, message, values = self.core.diagnostics()
        self._last_diag_key = (level, message)
        status = DiagnosticStatus(level=LEVELS[level], name='pend_bridge: serial link',
                                  message=message, hardware_id=self.core.link.port or 'none')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._pub_diag.publish(arr)


def main(args=None):
    # Signals, and a service's work that raised: PWM 0 and STOP go out (ros_run's on_exit).
    node = ros_run.run(SerialBridge, lambda node: node.core.shutdown(), args=args, name='serial_bridge',
                       until=lambda node: node.failure is not None)
    if node.failure is not None:
        raise SystemExit(1)


if __name__ == '__main__':
    main()
