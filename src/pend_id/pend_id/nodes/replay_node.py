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
for subscribers to connect), ``wait_for_subscribers`` (string[], read-only: recorded topic names;
the play, then ``delay``, starts once each of them has a subscriber, so a node started beside the
replay misses nothing however long DDS discovery takes), ``live_control`` (bool, read-only, default false: see above), ``clock``
(bool, read-only: publish ``/clock`` (rosgraph_msgs/Clock) from the bag's recorded times, for nodes run
with ``use_sim_time``).

The node maps its parameters and publishers onto its ROS-free core, :mod:`pend_id.data.playback`
(the bag and topic checks, the safety rules, the player and its timing).
"""
from functools import partial

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from pend_plant import ros_run

from ..data.bagfile import BagError
from ..data.playback import (DISCOVERY_S, RULES, Player, live_plant, live_refusal, open_bag, out_topic,
                             wait_for_plant, waited_topics)
from .common import describe, log_at, message_class, set_result, validate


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
        self.declare_parameter('wait_for_subscribers', [''], describe(
            'recorded topics the play waits for a subscriber on before its delay starts; empty: none',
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
        self.pubs = {}
        self.player = Player(p['rate'], p['loop'], self._send, partial(log_at, self.get_logger()), rclpy.ok,
                             live=self.live, plant_up=lambda: live_plant(self.count_publishers, self.player.topics),
                             unheard=self._unheard)
        self.done = self.player.done
        if p['bag']:
            self._begin(*open_bag(p['bag'], p['topics']))
        else:
            self.get_logger().warn('no bag to play yet: set the parameter bag')
        self.add_on_set_parameters_callback(self._on_params)

    def _begin(self, path, topics, duration):
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        if self.live:
            busy = wait_for_plant(lambda: live_plant(self.count_publishers), DISCOVERY_S)
            if busy:
                raise ValueError(live_refusal(busy))
        self.waited = waited_topics(self.get_parameter('wait_for_subscribers').value, topics)
        self.pubs = {t: self.create_publisher(message_class(typ), out_topic(t, self.live), qos)
                     for t, typ in topics.items()}
        self.get_logger().info(f'playing {path} ({duration:.2f} s, '
                               f'{", ".join(out_topic(t, self.live) for t in topics)}) at rate '
                               f'{self.player.rate:g}{", looping" if self.player.loop else ""}')
        self.player.begin(path, topics, self.get_parameter('delay').value)

    def _unheard(self):
        """The topics of ``wait_for_subscribers`` no subscriber has matched yet (as published)."""
        return [self.pubs[t].topic_name for t in self.waited if self.pubs[t].get_subscription_count() == 0]

    def _on_params(self, params):
        reason, opened = self.player.change({q.name: q.value for q in params},
                                            self.get_parameter('topics').value)
        if opened:
            try:
                self._begin(*opened)
            except ValueError as err:
                reason = str(err)
        return set_result(reason)

    def _send(self, topic, data, t_ns):
        """Publish one recorded message as it is in the bag (header stamps keep their values), and
        its recorded time on /clock."""
        self.pubs[topic].publish(data)
        if self._clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
            self._clock_pub.publish(msg)

    def stop(self):
        self.player.stop()


def main(args=None):
    ros_run.run(Replay, lambda node: node.stop(), args=args, name='replay', until=lambda node: node.done.is_set(),
                refused=(ValueError, BagError))


if __name__ == '__main__':
    main()
