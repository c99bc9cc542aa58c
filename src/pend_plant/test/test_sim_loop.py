"""plant_sim's ROS-free core (pend_plant.sim_loop): watchdog, lockstep, reset and stamps, driven
with plain numbers (the node's behaviour on DDS is tested in test/test_sim_node.py)."""
import math

import pytest

from pend_plant.sim_loop import SimLoop

PARAMS = {'model': 'utfpr2022', 'effects': [''], 'initial_state': [-1.0, 0.0, 0.02, 0.0],
          'noise_std': [0.0, 0.0], 'seed': 0, 'rate_hz': 100.0}
T0 = 5_000_000_000


def test_stamps_are_the_simulated_sample_times_and_each_step_reports_its_start():
    loop = SimLoop(PARAMS, T0)
    loop.command(10.0, 0.0)
    steps = [loop.tick(0.001 * k, 0.1)[0] for k in range(5)]
    assert [s.stamp - T0 for s in steps] == [10_000_000 * (k + 1) for k in range(5)]
    assert [s.from_stamp for s in steps[1:]] == [s.stamp for s in steps[:-1]]
    assert steps[0].from_stamp == T0 and all(s.command == 10.0 for s in steps)


def test_the_watchdog_zeroes_a_stale_command_and_says_so_once():
    loop = SimLoop(PARAMS, T0)
    loop.command(20.0, 0.0)
    step, note = loop.tick(0.09, 0.1)
    assert step.command == 20.0 and note is None         # within the timeout
    step, note = loop.tick(0.2, 0.1)
    assert step.command == 0.0 and note == 'no pwm_cmd for 0.1 s: command zeroed'
    step, note = loop.tick(0.21, 0.1)
    assert step.command == 0.0 and note is None          # said once per outage
    assert loop.command(5.0, 0.22) == ('info', 'pwm_cmd is back')
    assert loop.tick(0.23, 0.1)[0].command == 5.0


def test_lockstep_waits_for_the_answer_then_steps_with_zero_after_the_timeout():
    loop = SimLoop(PARAMS, T0, lockstep=True)
    loop.command(10.0, 0.0)
    assert loop.tick(0.0, 0.1)[0] is not None           # answered before the first state
    assert loop.tick(0.05, 0.1) == (None, None)         # no answer to that state yet: wait
    loop.command(12.0, 0.06)
    assert loop.tick(0.07, 0.1)[0].command == 12.0
    assert loop.tick(0.10, 0.1) == (None, None)
    step, note = loop.tick(0.25, 0.1)                   # the wait timed out: 0 %
    assert step.command == 0.0 and 'zeroed' in note


def test_a_reset_drops_commands_until_the_first_state_after_it():
    loop = SimLoop(PARAMS, T0)
    loop.command(30.0, 0.0)
    loop.tick(0.01, 0.1)
    x0 = loop.reset(PARAMS['initial_state'], T0 + 10**9)
    assert x0[0] == pytest.approx(loop.sim.state[0]) and x0[0] > 0
    loop.command(30.0, 0.02)                            # answers the plant before the reset
    step, _ = loop.tick(0.03, 0.1)
    assert step.command == 0.0 and step.from_stamp == T0 + 10**9
    loop.command(7.0, 0.04)
    assert loop.tick(0.05, 0.1)[0].command == 7.0


def test_refused_values_say_why_and_keep_the_plant():
    loop = SimLoop(PARAMS, T0)
    sim = loop.sim
    assert loop.command(math.nan, 0.0) == ('warn', 'ignored non-finite pwm_cmd nan') and loop.cmd == 0.0
    with pytest.raises(ValueError, match='initial_state must be 4 finite numbers'):
        loop.rebuild({**PARAMS, 'initial_state': [0.4, 0.0, math.inf, 0.0]})
    with pytest.raises(ValueError, match='noise_std'):
        loop.rebuild({**PARAMS, 'noise_std': [-1.0, 0.0]})
    with pytest.raises(ValueError, match='is an arm plant; this node serves a cart-pole plant'):
        loop.rebuild({**PARAMS, 'model': 'cefetmg2024'})
    assert loop.sim is sim
