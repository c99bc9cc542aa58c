"""The replay node's ROS-free core (pend_id.data.playback): bag and topic checks, the safety rules,
and the player on a bag written here (order, passes, loop, rate, stops)."""
import threading
import time

import pytest

from pend_id.data.bagfile import BagError, BagRecorder, serialize, typestore
from pend_id.data.playback import (Player, live_plant, live_refusal, open_bag, out_topic,
                                   wait_for_plant, waited_topics)

FLOAT = 'std_msgs/msg/Float64'
T0 = 1_700_000_000 * 10**9
TS = typestore()


def write_bag(path, n=20, period_ns=10_000_000, topics=('/pwm_cmd', '/joint_states')):
    """``n`` Float64 messages ``period_ns`` apart, taking turns on ``topics``; payload k."""
    with BagRecorder(path, 'mcap') as bag:
        for k in range(n):
            bag.write(topics[k % len(topics)], FLOAT, serialize(TS.types[FLOAT](data=float(k)), FLOAT),
                      T0 + k * period_ns)
    return path


class Sent:
    """The player's callables, recording what it sends and reports."""

    def __init__(self, fail=None, alive=True):
        self.messages, self.lines, self.fail, self.is_alive = [], [], fail, alive

    def send(self, topic, data, t_ns):
        if self.fail:
            raise self.fail
        self.messages.append((topic, t_ns))

    def report(self, level, text):
        self.lines.append((level, text))

    def alive(self):
        return self.is_alive


def player(sent, rate=100.0, loop=False, **kw):
    return Player(rate, loop, sent.send, sent.report, sent.alive, **kw)


def test_live_topics_go_under_replay_unless_live_control():
    assert out_topic('/pwm_cmd', False) == '/replay/pwm_cmd'
    assert out_topic('joint_states', False) == '/replay/joint_states'
    assert out_topic('/excitation', False) == '/excitation'
    assert out_topic('/pwm_cmd', True) == '/pwm_cmd'


def test_a_plant_is_another_node_publishing_a_plant_topic():
    counts = {'/joint_states': 1, '/pwm_applied': 0}
    assert live_plant(counts.get) == 'joint_states'
    assert live_plant(counts.get, ['/joint_states']) == ''             # only our own publisher
    counts['/pwm_applied'] = 1
    assert live_plant(counts.get, ['joint_states']) == 'pwm_applied'
    assert 'another node publishes /pwm_applied' in live_refusal('pwm_applied')


def test_the_plant_is_looked_for_until_discovery_had_its_time():
    answers = iter(['', '', 'joint_states'])
    assert wait_for_plant(lambda: next(answers), 5.0) == 'joint_states'
    start = time.monotonic()
    assert wait_for_plant(lambda: '', 0.2) == ''
    assert time.monotonic() - start >= 0.2


def test_open_bag_checks_the_topics_to_play(tmp_path):
    bag = write_bag(tmp_path / 'b')
    path, topics, duration = open_bag(str(bag), [''])
    assert path == bag and topics == {'/pwm_cmd': FLOAT, '/joint_states': FLOAT}
    assert duration == pytest.approx(0.19)
    assert open_bag(str(bag), ['pwm_cmd', ' '])[1] == {'/pwm_cmd': FLOAT}
    with pytest.raises(ValueError, match='has no topic setpoint'):
        open_bag(str(bag), ['/setpoint'])
    with pytest.raises(BagError, match='no metadata.yaml'):
        open_bag(str(tmp_path / 'missing'), [])


def test_a_pass_sends_every_message_in_order_at_the_recorded_pace(tmp_path):
    bag = write_bag(tmp_path / 'b', n=10, period_ns=20_000_000)
    sent = Sent()
    p = player(sent, rate=2.0)
    p.path, p.topics = bag, ['/pwm_cmd', '/joint_states']
    start = time.monotonic()
    p.play(0.0)
    assert time.monotonic() - start >= 0.18 / 2.0 - 0.005          # never ahead of the schedule
    assert sent.messages == [(('/pwm_cmd', '/joint_states')[k % 2], T0 + k * 20_000_000) for k in range(10)]
    assert sent.lines == [('ok', 'replay pass 1 done: 10 messages')] and p.done.is_set()


def test_loop_restarts_until_it_is_turned_off(tmp_path):
    bag = write_bag(tmp_path / 'b', n=5, period_ns=1_000_000)
    sent = Sent()
    p = player(sent, loop=True)
    p.begin(bag, ['/pwm_cmd'], 0.0)
    deadline = time.monotonic() + 10
    while len(sent.lines) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert p.change({'loop': False}, [''])[0] is None
    assert p.done.wait(10)
    assert all(line == ('ok', f'replay pass {k + 1} done: 3 messages') for k, line in enumerate(sent.lines))
    assert len(sent.lines) >= 2 and len(sent.messages) == 3 * len(sent.lines)


def test_parameter_changes_are_checked_and_one_bag_is_played(tmp_path):
    bag = write_bag(tmp_path / 'b', n=4)
    sent = Sent()
    p = player(sent)
    assert 'rate' in p.change({'rate': 0.0}, [''])[0]
    assert p.change({'rate': 4.0, 'loop': True}, [''])[0] is None and (p.rate, p.loop) == (4.0, True)
    assert p.change({'bag': ''}, ['']) == (None, None)              # still waiting for one
    assert 'no metadata.yaml' in p.change({'bag': str(tmp_path / 'missing')}, [''])[0]
    reason, opened = p.change({'bag': str(bag)}, ['pwm_cmd'])
    assert reason is None and opened[1] == {'/pwm_cmd': FLOAT}
    p.begin(opened[0], opened[1], 5.0)
    assert p.change({'bag': str(bag)}, [''])[0] == f'already playing {bag}: start another replay node for ' \
        'another bag'
    p.stop()                                                         # in the delay: nothing sent
    assert sent.messages == [] and not p._thread.is_alive()


def test_live_control_stops_when_a_plant_starts_publishing(tmp_path):
    bag = write_bag(tmp_path / 'b', n=6, topics=('/excitation', '/pwm_cmd'))
    sent = Sent()
    p = player(sent, live=True, plant_up=lambda: 'joint_states')
    p.path, p.topics = bag, ['/excitation', '/pwm_cmd']
    p.play(0.0)
    assert sent.messages == [('/excitation', T0)]                    # the first live one is not sent
    assert sent.lines == [('error', 'replay stopped: a plant started publishing')] and p.done.is_set()


def test_a_send_failing_at_shutdown_ends_the_play_quietly(tmp_path):
    bag = write_bag(tmp_path / 'b', n=3)
    sent = Sent(fail=RuntimeError('context invalid'), alive=False)
    p = player(sent)
    p.path, p.topics = bag, ['/pwm_cmd']
    p.play(0.0)
    assert sent.lines == [] and p.done.is_set()
    sent.is_alive = True                                             # not shutting down: raised
    p = player(sent)
    p.path, p.topics = bag, ['/pwm_cmd']
    with pytest.raises(RuntimeError):
        p.play(0.0)
    assert p.done.is_set()


def test_a_rate_change_goes_on_from_the_last_message(tmp_path):
    bag = write_bag(tmp_path / 'b', n=3, period_ns=2_000_000_000, topics=('/pwm_cmd',))
    sent = Sent()
    p = player(sent, rate=1.0)
    p.path, p.topics = bag, ['/pwm_cmd']
    thread = threading.Thread(target=p.play, args=(0.0,))
    start = time.monotonic()
    thread.start()
    deadline = time.monotonic() + 10
    while not sent.messages and time.monotonic() < deadline:
        time.sleep(0.005)
    p.set_rate(100.0)                    # 2 s apart at rate 1; then 20 ms apart
    thread.join(10)
    assert len(sent.messages) == 3 and time.monotonic() - start < 1.5


def test_the_play_waits_for_its_subscribers_before_the_delay(tmp_path):
    # deterministic: the "subscriber" appears after the third question, however long that takes
    bag = write_bag(tmp_path / 'b', n=4)
    sent = Sent()
    asked = []

    def unheard():
        asked.append(len(sent.messages))
        return ['/replay/joint_states'] if len(asked) <= 3 else []
    p = player(sent, unheard=unheard)
    p.path, p.topics = bag, ['/pwm_cmd']
    p.play(0.0)
    assert asked[:4] == [0, 0, 0, 0] and len(sent.messages) == 2    # nothing sent while unheard
    assert sent.lines[0] == ('ok', 'waiting for a subscriber on /replay/joint_states')
    # stopped while waiting: nothing sent, the play ends
    sent = Sent()
    p = player(sent, unheard=lambda: ['/replay/joint_states'])
    p.begin(bag, ['/pwm_cmd'], 0.0)
    p.stop()
    assert sent.messages == [] and p.done.is_set() and not p._thread.is_alive()


def test_the_topics_waited_for_are_played_ones():
    topics = {'/pwm_cmd': FLOAT, '/joint_states': FLOAT}
    assert waited_topics(['joint_states', ' '], topics) == ['/joint_states']
    assert waited_topics([''], topics) == []
    with pytest.raises(ValueError, match=r'wait_for_subscribers: setpoint is not played \(playing /joint_states, /pwm_cmd\)'):
        waited_topics(['/setpoint'], topics)
