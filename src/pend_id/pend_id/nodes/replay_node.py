"""``replay``: publish a recorded bag on its topics at the recorded timing, so the same controllers and
tools run on recorded data.

The serialized messages are published as they are in the bag (``Publisher.publish(bytes)``): header
stamps keep their recorded values. Message ``k`` goes out ``(t_k - t_0) / rate`` s after the start
(``t`` the recorded receive time). With ``loop`` the bag restarts after its last message; otherwise
the node exits when the bag is done.

Safety: a replay must never drive a live plant. Commands and plant states (:data:`LIVE_TOPICS`:
``pwm_cmd``, ``joint_states``, ``pwm_applied``, ``setpoint``, ``cart_goto``) are published under
``replay/`` (``/replay/joint_states``, ...) unless ``live_control`` is true, in so many words; and even
then the node refuses to start while another node publishes ``joint_states`` or ``pwm_applied`` (a
plant or a bridge is up). Controllers also reject the recorded, stale header stamps.

Parameters: ``bag`` (folder; if empty at start, the node waits until it is set, then plays it),
``topics`` (string[]; empty = all), ``rate`` (time factor > 0, 2 = twice as fast; may be changed while
playing), ``loop`` (bool, may be changed while playing), ``delay`` (s to wait before the first message,
for subscribers to connect), ``live_control`` (bool, read-only, default false: see above), ``clock``
(bool, read-only: publish ``/clock`` (rosgraph_msgs/Clock) from the bag's recorded times, for nodes run
with ``use_sim_time``).
"""
import os
import threading
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from pend_plant import ros_run

from ..data.bagfile import BagError, bag_info, iter_raw
from .common import describe, message_class, number_in, set_result, validate

LIVE_TOPICS = ('pwm_cmd', 'joint_states', 'pwm_applied', 'setpoint', 'cart_goto')
"""Topics that move or describe the real plant: replayed under ``replay/`` unless ``live_control``."""
PLANT_TOPICS = ('joint_states', 'pwm_applied')
"""Published by a live plant (``plant_sim``, ``serial_bridge``): with ``live_control`` the replay
refuses while another node publishes one of them."""

DISCOVERY_S = 5.0
"""With ``live_control``, how long the replay looks for a live plant before it publishes anything:
DDS discovery takes a while (2.7 s seen on a loaded machine), and a check at once saw no plant next
to a running bridge: its first messages went out on the live topics before the per-message check
caught it."""

RULES = {'rate': number_in(0.0, 100.0, '(time factor)', open_low=True), 'delay': number_in(0.0, 60.0, 's')}


class Replay(Node):
    def __init__(self):
        super().__init__('replay')
        self.declare_parameter('bag', '', describe(
            'bag folder to play; empty: wait until it is set (then play it)'))
        self.declare_parameter('topics', [''], describe('topics to play; empty: all', read_only=True))
        self.declare_parameter('rate', 1.0, describe('time factor: 2 plays twice as fast', lo=0.01, hi=100.0))
        self.declare_parameter('loop', False, describe('restart the bag after its last message'))
        self.declare_parameter('delay', 1.0, describe('s before the first message', lo=0.0, hi=60.0,
                                                      read_only=True))
        self.declare_parameter('live_control', False, describe(
            'publish pwm_cmd, joint_states, pwm_applied, setpoint, cart_goto under their own names '
            '(else under replay/); refused while a plant publishes', read_only=True))
        self.declare_parameter('clock', False, describe('publish /clock from the recorded times',
                                                        read_only=True))
        self.live = bool(self.get_parameter('live_control').value)
        self._clock_pub = (self.create_publisher(Clock, '/clock', 10)
                           if self.get_parameter('clock').value else None)
        p = {n: self.get_parameter(n).value for n in ('bag', 'topics', 'rate', 'loop', 'delay')}
        reason = validate(RULES, p)
        if reason:
            raise ValueError(reason)
        self.rate = p['rate']
        self.loop = p['loop']
        self._reanchor = False
        self.done = threading.Event()
        self._stop = threading.Event()
        self._thread = None
        self.path = None
        if p['bag']:
            self._begin(*self._open(p['bag']))
        else:
            self.get_logger().warn('no bag to play yet: set the parameter bag')
        self.add_on_set_parameters_callback(self._on_params)

    def _open(self, bag):
        """Check the bag and the topics to play: (path, {topic: type}, duration s) or ValueError/BagError."""
        path = Path(os.path.expanduser(bag))
        info = bag_info(path)
        wanted = {t.strip().lstrip('/') for t in self.get_parameter('topics').value if t.strip()}
        missing = wanted - {t.lstrip('/') for t in info['topics']}
        if missing:
            raise ValueError(f'{path} has no topic {", ".join(sorted(missing))} '
                             f'(it has {", ".join(sorted(info["topics"]))})')
        topics = {t: v['type'] for t, v in info['topics'].items() if not wanted or t.lstrip('/') in wanted}
        if not topics or sum(info['topics'][t]['count'] for t in topics) == 0:
            raise ValueError(f'{path}: no messages to play')
        return path, topics, info['duration_s']

    def out_topic(self, topic):
        """Where a recorded topic is published: commands and plant states under replay/."""
        name = topic.lstrip('/')
        return topic if self.live or name not in LIVE_TOPICS else f'/replay/{name}'

    def live_plant(self):
        """The plant topics someone else publishes now ('' if none)."""
        for name in PLANT_TOPICS:
            own = 1 if any(t.lstrip('/') == name for t in getattr(self, 'topics', ())) else 0
            if self.count_publishers(f'/{name}') > own:
                return name
        return ''

    def _begin(self, path, topics, duration):
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        if self.live:
            end = time.monotonic() + DISCOVERY_S
            busy = self.live_plant()
            while not busy and time.monotonic() < end:
                time.sleep(0.05)
                busy = self.live_plant()
            if busy:
                raise ValueError(f'live_control refused: another node publishes /{busy} (a plant or '
                                 'a bridge is running); a replay must not drive it')
        self.path, self.topics = path, list(topics)
        self.pubs = {t: self.create_publisher(message_class(typ), self.out_topic(t), qos)
                     for t, typ in topics.items()}
        self.get_logger().info(f'playing {path} ({duration:.2f} s, '
                               f'{", ".join(self.out_topic(t) for t in self.topics)}) at rate '
                               f'{self.rate:g}{", looping" if self.loop else ""}')
        self._thread = threading.Thread(target=self._play, args=(self.get_parameter('delay').value,),
                                        daemon=True)
        self._thread.start()

    def _on_params(self, params):
        values = {q.name: q.value for q in params}
        reason = validate(RULES, values)
        opened = None
        if reason is None and 'bag' in values:
            if self._thread is not None:
                reason = f'already playing {self.path}: start another replay node for another bag'
            elif values['bag']:
                try:
                    opened = self._open(values['bag'])
                except (ValueError, BagError) as err:
                    reason = str(err)
        if reason is None:
            if 'rate' in values:
                self.rate = float(values['rate'])
                self._reanchor = True
            if 'loop' in values:
                self.loop = bool(values['loop'])
            if opened:
                try:
                    self._begin(*opened)
                except ValueError as err:
                    reason = str(err)
        return set_result(reason)

    def _wait_until(self, target):
        """Sleep until ``target()`` (monotonic s); False if the node stops first."""
        while not self._stop.is_set():
            left = target() - time.monotonic()
            if left <= 0:
                return True
            self._stop.wait(min(left, 0.05))
        return False

    def _play(self, delay):
        start = time.monotonic() + delay
        if not self._wait_until(lambda: start):
            return
        passes = 0
        try:
            while not self._stop.is_set():
                count, last = 0, None
                anchor = None                      # (monotonic s, bag ns) that map onto each other
                for topic, _, t_ns, data in iter_raw(self.path, self.topics):
                    if anchor is None:
                        anchor = (time.monotonic(), t_ns)

                    def target():
                        nonlocal anchor
                        if self._reanchor:         # rate changed: keep going from the last message
                            self._reanchor = False
                            anchor = (time.monotonic(), last if last is not None else t_ns)
                        return anchor[0] + (t_ns - anchor[1]) * 1e-9 / self.rate

                    if not self._wait_until(target):
                        return
                    try:
                        if self.live and topic.lstrip('/') in LIVE_TOPICS and self.live_plant():
                            self.get_logger().error('replay stopped: a plant started publishing')
                            return
                        self.pubs[topic].publish(data)
                        if self._clock_pub is not None:
                            msg = Clock()
                            msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
                            self._clock_pub.publish(msg)
                    except Exception:              # the context went down under us (Ctrl-C)
                        if not rclpy.ok():
                            return
                        raise
                    count, last = count + 1, t_ns
                passes += 1
                self.get_logger().info(f'replay pass {passes} done: {count} messages')
                if not self.loop:
                    break
        except BagError as err:
            self.get_logger().error(f'replay stopped: {err}')
        finally:
            self.done.set()

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


def main(args=None):
    ros_run.run(Replay, lambda node: node.stop(), args=args, name='replay', until=lambda node: node.done.is_set(),
                refused=(ValueError, BagError))


if __name__ == '__main__':
    main()
