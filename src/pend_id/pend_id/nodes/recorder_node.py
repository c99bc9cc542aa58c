"""``recorder``: record a list of topics to a crash-safe rosbag2 bag (MCAP or sqlite3).

Each topic is subscribed as soon as a publisher makes its type known, with ``raw=True``: the bag holds
the serialized messages exactly as they came off the wire, stamped with their receive time. The bag is
one MCAP file flushed every ``chunk_duration`` s (a file per chunk with sqlite3;
:class:`pend_id.data.bagfile.BagRecorder`): Ctrl-C or SIGTERM closes it cleanly; after a SIGKILL the readers
salvage all but the last ``chunk_duration`` (+0.1) s.

Parameters (read-only, set at start): ``topics`` (string[]), ``bag`` (output folder; empty: a new
``rec_<UTC time>`` folder in ``bag_folder``), ``bag_folder``, ``storage`` (mcap | sqlite3),
``chunk_duration`` (s). The bag is created when the first message arrives (no empty bags).
"""
import datetime
import os
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from pend_plant import ros_run

from ..data.bagfile import STORAGES, BagError, BagRecorder
from .common import describe, message_class, number_in, offered_qos, one_of, validate

RULES = {'storage': one_of(*STORAGES), 'chunk_duration': number_in(0.05, 60.0, 's')}


def new_bag_path(folder, prefix):
    """``folder/<prefix>_<UTC date-time>``, suffixed if it exists already."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%d_%H%M%S')
    folder = Path(os.path.expanduser(folder))
    path, n = folder / f'{prefix}_{stamp}', 1
    while path.exists():
        path, n = folder / f'{prefix}_{stamp}_{n}', n + 1
    return path


class Recorder(Node):
    def __init__(self):
        super().__init__('recorder')
        self.declare_parameter('topics', ['joint_states', 'pwm_cmd', 'pwm_applied', 'setpoint'], describe(
            'topics to record (relative names resolve in the node namespace)', read_only=True))
        self.declare_parameter('bag', '', describe(
            'bag folder to create; empty: rec_<UTC time> inside bag_folder', read_only=True))
        self.declare_parameter('bag_folder', 'bags', describe('where new bags go', read_only=True))
        self.declare_parameter('storage', 'mcap', describe(
            'rosbag2 storage plugin', read_only=True, choices=sorted(STORAGES)))
        self.declare_parameter('chunk_duration', 0.5, describe(
            's of record time per bag file: what a SIGKILL can lose', lo=0.05, hi=60.0, read_only=True))
        p = {n: self.get_parameter(n).value for n in ('topics', 'bag', 'bag_folder', 'storage', 'chunk_duration')}
        reason = validate(RULES, p)
        if reason:
            raise ValueError(reason)
        topics = [t for t in p['topics'] if t.strip()]
        if not topics:
            raise ValueError('parameter topics is empty: nothing to record')
        self._wanted = {self.resolve_topic_name(t): None for t in topics}
        self._p = p
        self.bag = None                  # created with the first message: no empty bags
        self._closed = False
        self._subs = []
        self.create_timer(0.1, self._tick)
        where = p['bag'] or os.path.join(p['bag_folder'], 'rec_<UTC time>')
        self.get_logger().info(f'recording {", ".join(self._wanted)} to {where} ({p["storage"]}); '
                               'the bag is created with the first message')
        self._discover()

    def _open(self):
        p = self._p
        path = Path(os.path.expanduser(p['bag'])) if p['bag'] else new_bag_path(p['bag_folder'], 'rec')
        path.parent.mkdir(parents=True, exist_ok=True)
        self.bag = BagRecorder(path, p['storage'], p['chunk_duration'],
                               custom_data={'recorder': 'pend_id recorder', 'topics': ','.join(self._wanted)},
                               threaded=True, qos=lambda topic: offered_qos(self, topic))
        self.get_logger().info(f'bag opened: {path}')

    def _discover(self):
        for name, types in self.get_topic_names_and_types():
            if name in self._wanted and self._wanted[name] is None:
                msgtype = types[0]
                try:
                    cls = message_class(msgtype)
                except (ImportError, AttributeError, ValueError) as err:
                    self.get_logger().error(f'cannot record {name}: type {msgtype} unavailable ({err})')
                    self._wanted[name] = 'unavailable'
                    continue
                infos = self.get_publishers_info_by_topic(name)
                best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
                qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                                 else ReliabilityPolicy.RELIABLE)
                self._subs.append(self.create_subscription(
                    cls, name, lambda data, n=name, t=msgtype: self._on_msg(n, t, data), qos, raw=True))
                self._wanted[name] = msgtype
                self.get_logger().info(f'subscribed {name} [{msgtype}]')

    def _on_msg(self, topic, msgtype, data):
        if self._closed:
            return
        if self.bag is None:
            try:
                self._open()
            except (BagError, OSError) as err:
                self.get_logger().error(f'cannot create the bag, nothing is recorded: {err}')
                self._closed = True
                return
        try:
            self.bag.write(topic, msgtype, data, self.get_clock().now().nanoseconds)
        except BagError as err:
            self.get_logger().error(str(err))

    def _tick(self):
        try:
            if self.bag is not None and not self._closed:
                self.bag.tick(self.get_clock().now().nanoseconds)
        except BagError as err:
            self.get_logger().error(str(err))
        if any(v is None for v in self._wanted.values()):
            self._discover()

    def close(self):
        if self._closed:
            return
        self._closed = True
        if self.bag is None:
            self.get_logger().info('no message arrived: no bag written')
            return
        try:
            self.bag.close()
        except BagError as err:
            self.get_logger().error(str(err))
        counts = ', '.join(f'{t}: {n}' for t, n in sorted(self.bag.counts.items())) or 'no messages'
        self.get_logger().info(f'bag closed: {self.bag.path} ({counts})')


def main(args=None):
    ros_run.run(Recorder, lambda node: node.close(), args=args, name='recorder')


if __name__ == '__main__':
    main()
