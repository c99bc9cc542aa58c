"""The identifier's core without ROS: a controller's stamped command is paired with the excitation of
the state it answers, whatever order the two topics arrive in; the set-point schedule; the end of a
recording at a state whose applied command is recorded."""
import pytest

from pend_id.identifier.core import PARAMS, IdentifierCore

TS_NS = 10_000_000
T0 = 1_000_000_000_000


class Harness:
    def __init__(self, tmp_path, **overrides):
        self.values = {name: p.default for name, p in PARAMS.items()}
        self.values.update({'mode': 'on_controller', 'excitation': 'prmls', 'levels': 3, 'amplitude': 10.0,
                            'min_hold': 0.01, 'duration': 0.5, 'bag_folder': str(tmp_path),
                            'sensor_timeout': 5.0, 'command_timeout': 5.0}, **overrides)
        self.sent, self.setpoints, self.reports, self.now = [], [], [], T0
        self.core = IdentifierCore(lambda: dict(self.values), lambda u, e: self.sent.append((u, e)),
                                   lambda *a, **k: self.reports.append(a), lambda f: tmp_path / f'id_{len(self.reports)}',
                                   lambda: self.now, 0.05, publish_setpoint=self.setpoints.append)

    def state(self, k, x=0.433, theta=0.0):
        self.now = T0 + k * TS_NS
        self.core.on_joints(self.now, T0 + k * TS_NS, x, theta)

    def ctrl(self, value, k=None):
        self.core.on_ctrl(self.now, value, None if k is None else T0 + k * TS_NS)

    def start(self):
        ok, message = self.core.start(self.now)
        assert ok, message


def excitation_at(h, k):
    return h.core.exp.excitation(k * TS_NS * 1e-9, 0.0)


def test_a_stamped_command_ahead_of_its_state_waits_for_it_and_gets_its_excitation(tmp_path):
    h = Harness(tmp_path)
    h.state(0)
    h.ctrl(1.0, 0)
    h.start()
    for k in range(1, 30):
        if k % 3 == 0:            # the command arrives before the state it answers
            h.ctrl(float(k), k)
            n = len(h.sent)
            h.state(k)
            assert len(h.sent) == n + 1       # sent when its state came
        else:
            h.state(k)
            h.ctrl(float(k), k)
        u, e = h.sent[-1]
        assert e == excitation_at(h, k - 1)  # the experiment's time starts at its first state (k = 1)
        assert u == pytest.approx(k + e)
    # a plain copy of the same command (pwm_ctrl beside pwm_ctrl_stamped) is not forwarded again
    n = len(h.sent)
    h.ctrl(29.0)
    assert len(h.sent) == n


def test_plain_commands_alone_go_with_the_last_state(tmp_path):
    h = Harness(tmp_path)
    h.state(0)
    h.ctrl(0.0)
    h.start()
    for k in range(1, 10):
        h.state(k)
        h.ctrl(2.0)
        assert h.sent[-1] == (pytest.approx(2.0 + excitation_at(h, k - 1)), excitation_at(h, k - 1))


def test_the_set_point_steps_go_out_before_the_command_of_the_sample_before(tmp_path):
    h = Harness(tmp_path, **{'setpoint.levels': [0.3, 0.5], 'setpoint.period': 0.05, 'duration': 0.3})
    h.state(0)
    h.ctrl(0.0, 0)
    h.start()
    assert h.setpoints == [0.3]               # the first level, before the first state
    for k in range(1, 12):
        h.state(k)
        h.ctrl(0.0, k)
    # sent with the command answering sample j, for sample j + 1 (experiment samples: k - 1)
    assert h.setpoints[1:] == [0.3 if ((j + 1) // 5) % 2 == 0 else 0.5 for j in range(11)]


def test_the_recording_ends_at_a_state_whose_applied_command_is_recorded(tmp_path):
    h = Harness(tmp_path, duration=0.05, tail=0.02)
    h.state(0)
    h.ctrl(0.0, 0)
    h.start()
    k = 0
    while h.core.state == 'running':
        k += 1
        h.state(k)
        h.core.on_applied(T0 + (k - 1) * TS_NS)
        h.ctrl(0.0, k)
    for _ in range(3):                        # the tail: two states, then one more is its end
        k += 1
        h.state(k)
    assert h.core.state == 'tail'             # waiting for the applied command of state k
    h.core.on_applied(T0 + (k - 1) * TS_NS)
    assert h.core.state == 'tail'
    h.core.on_applied(T0 + k * TS_NS)
    assert h.core.state in ('closing', 'idle')
