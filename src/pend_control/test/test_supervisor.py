"""Operating limits and the sensor watchdog."""
import math

from pend_control.supervisor import DISABLED, RUNNING, TRIPPED, Supervisor
from pend_plant.limits import OperatingLimits


def sup():
    return Supervisor(OperatingLimits.for_rail(0.866), timeout=0.1)


def test_starts_disabled_and_needs_fresh_data_to_enable():
    s = sup()
    assert s.state == DISABLED and s.command(50.0) == 0.0
    assert not s.enable(0.0)[0]
    s.observe(0.0, (0.433, 0, 0.01, 0))
    assert not s.enable(0.5)[0]          # stale
    assert s.enable(0.05)[0] and s.state == RUNNING
    assert s.command(50.0) == 50.0
    assert s.command(math.nan) == 0.0


def test_refuses_to_enable_outside_the_limits():
    s = sup()
    s.observe(0.0, (0.01, 0, 0, 0))
    ok, msg = s.enable(0.0)
    assert not ok and 'cart' in msg


def test_leaving_the_limits_trips_with_a_reason():
    s = sup()
    s.observe(0.0, (0.433, 0, 0, 0))
    s.enable(0.0)
    assert s.observe(0.01, (0.433, 0, math.radians(30), 0)) is None
    why = s.observe(0.02, (0.433, 0, math.radians(37), 0))
    assert 'pole' in why and s.state == TRIPPED and s.command(10.0) == 0.0
    s2 = sup()
    s2.observe(0.0, (0.433, 0, 0, 0))
    s2.enable(0.0)
    assert 'cart' in s2.observe(0.01, (0.83, 0, 0, 0))


def test_watchdog_trips_when_states_stop():
    s = sup()
    s.observe(0.0, (0.433, 0, 0, 0))
    s.enable(0.0)
    assert s.check_timeout(0.05) is None
    why = s.check_timeout(0.2)
    assert 'no state message' in why and s.state == TRIPPED
    s.disable()
    assert s.state == DISABLED


def test_a_trip_latches_until_an_explicit_reset():
    s = sup()
    s.observe(0.0, (0.433, 0, 0, 0))
    s.enable(0.0)
    assert 'pole' in s.observe(0.01, (0.433, 0, math.radians(40), 0))
    s.observe(0.02, (0.433, 0, 0, 0))                      # back inside, fresh data
    ok, msg = s.enable(0.02)
    assert not ok and 'call reset' in msg and s.state == TRIPPED
    s.disable('trip cleared by reset')                      # what ~/reset does
    assert s.enable(0.02)[0] and s.state == RUNNING
