"""Each effect's own signature: what it does to the plant that nothing else does the same way."""
import math

import numpy as np
import pytest

from pend_plant.effects import CATALOG, EffectError, make_effect
from pend_plant.effect_spec import format_effect, parse_effect
from pend_plant.model import load_model
from pend_plant.simulate import forced_response

BASE = load_model('utfpr2022').with_params({'plant.rail_length': 0.0})
GAIN = BASE.actuator.gain
MASS = BASE.plant.cart_mass + BASE.plant.pole_mass


def hanging(v=0.0, theta=math.pi, omega=0.0):
    return np.array([0.0, v, theta, omega])


def run(effects, u, x0, **kw):
    return forced_response(BASE.with_effects(*effects), u, x0, **kw)


def test_catalog_has_the_issue_ids_and_documents_every_parameter():
    required = {'cart_viscous', 'cart_coulomb', 'cart_stribeck', 'pole_viscous', 'pole_coulomb',
                'pole_stribeck', 'pole_air_drag', 'cart_bias_force', 'pwm_deadband', 'actuator_lag',
                'input_delay', 'belt_backlash', 'encoder_quantization'}
    assert required <= set(CATALOG)
    for cls in CATALOG.values():
        assert cls.story and cls.kind in ('cart_force', 'pole_torque', 'gravity', 'input', 'output')
        for p in cls.params:
            assert p.unit and p.doc and p.lower <= p.default <= p.upper


def test_effect_parameters_are_validated():
    with pytest.raises(EffectError, match='nan'):
        make_effect('cart_viscous', b_v=float('nan'))
    with pytest.raises(EffectError, match='outside'):
        make_effect('actuator_lag', tau=-1)
    with pytest.raises(EffectError, match='unknown'):
        make_effect('cart_viscous', mu=1)
    e = parse_effect('cart_stribeck:b_s=0.2,eta_s=0.01')
    assert e.values == {'b_s': 0.2, 'eta_s': 0.01}
    assert parse_effect(format_effect(e)) == e


def momentum(states):
    """Horizontal momentum of cart + pole: it changes only through external forces on the cart."""
    p = BASE.plant
    return MASS * states[:, 1] + p.pole_mass * p.pole_com_distance * np.cos(states[:, 2]) * states[:, 3]


def test_cart_viscous_gives_a_terminal_speed_force_over_b():
    r = run([make_effect('cart_viscous', b_v=2.0)], np.full(600, 1.0 / GAIN), hanging())
    assert r.states[-200:, 1].mean() == pytest.approx(1.0 / 2.0, rel=1e-2)
    dp = np.diff(momentum(r.states)) / 0.01
    np.testing.assert_allclose(dp, 1.0 - 2.0 * 0.5 * (r.states[1:, 1] + r.states[:-1, 1]), atol=2e-3)


def test_motor_back_emf_brakes_like_viscous_friction():
    r = run([make_effect('motor_back_emf', k_e=4.0)], np.full(600, 1.0 / GAIN), hanging())
    assert r.states[-200:, 1].mean() == pytest.approx(0.25, rel=1e-2)


def test_cart_coulomb_takes_momentum_at_a_constant_rate_and_stops():
    r = run([make_effect('cart_coulomb', b_c=0.2)], np.zeros(100), hanging(v=0.2))
    v = r.states[:, 1]
    sliding = np.flatnonzero(v > 0)[:-1]
    dp = np.diff(momentum(r.states))[sliding] / 0.01
    np.testing.assert_allclose(dp, -0.2, rtol=1e-6)
    assert v[-1] == 0.0


def test_cart_stribeck_breakaway_exceeds_sliding_force():
    effects = [make_effect('cart_coulomb', b_c=0.2), make_effect('cart_stribeck', b_s=0.2, eta_s=0.01)]
    u = np.full(100, 0.3 / GAIN)            # between sliding (0.2 N) and breakaway (0.4 N)
    at_rest = run(effects, u, hanging())
    assert np.ptp(at_rest.states[:, 0]) == 0.0
    sliding = run(effects, u, hanging(v=0.1))
    assert sliding.states[-1, 1] > 0.1       # once sliding, 0.3 N beats the 0.2 N friction


def _peaks(theta):
    dev = theta - math.pi
    return np.array([abs(dev[i]) for i in range(1, len(dev) - 1)
                     if abs(dev[i]) >= abs(dev[i - 1]) and abs(dev[i]) > abs(dev[i + 1])])


def test_pole_viscous_decays_geometrically():
    r = run([make_effect('pole_viscous', b_v=2e-4)], np.zeros(800), hanging(theta=math.pi - 0.1))
    p = _peaks(r.states[:, 2])[:8]
    ratios = p[1:] / p[:-1]
    assert np.all(ratios < 1) and np.ptp(ratios) < 0.01


def test_pole_coulomb_decays_linearly_and_stops():
    r = run([make_effect('pole_coulomb', b_c=2e-4)], np.zeros(1500), hanging(theta=math.pi - 0.1))
    p = _peaks(r.states[:, 2])
    steps = -np.diff(p[:6])
    assert np.ptp(steps) < 0.15 * steps.mean()
    assert r.states[-1, 3] == 0.0 and np.ptp(r.states[-100:, 2]) == 0.0


def test_pole_stribeck_holds_a_small_tilt_that_coulomb_alone_would_not():
    tilt = math.pi - 0.004
    grav = BASE.plant.pole_mass * BASE.plant.gravity * BASE.plant.pole_com_distance * math.sin(0.004)
    coulomb = make_effect('pole_coulomb', b_c=0.5 * grav)
    slides = run([coulomb], np.zeros(50), hanging(theta=tilt))
    assert np.ptp(slides.states[:, 2]) > 0
    held = run([coulomb, make_effect('pole_stribeck', b_s=grav, eta_s=0.05)], np.zeros(50), hanging(theta=tilt))
    assert np.ptp(held.states[:, 2]) == 0.0


def test_pole_air_drag_damps_large_swings_relatively_more():
    drag = [make_effect('pole_air_drag', c_d=2e-4)]
    big = _peaks(run(drag, np.zeros(300), hanging(theta=math.pi - 1.0)).states[:, 2])
    small = _peaks(run(drag, np.zeros(300), hanging(theta=math.pi - 0.1)).states[:, 2])
    big_decrement, small_decrement = 1 - big[1] / big[0], 1 - small[1] / small[0]
    assert big_decrement > 3 * small_decrement


def test_cart_bias_force_accelerates_the_free_cart():
    r = run([make_effect('cart_bias_force', f_b=-0.5)], np.zeros(50), hanging())
    np.testing.assert_allclose(np.diff(momentum(r.states)) / 0.01, -0.5, rtol=1e-6)


def test_pwm_deadband_hides_small_commands_and_shifts_large_ones():
    db = [make_effect('pwm_deadband', width=8.0)]
    assert np.all(np.abs(run(db, np.full(50, 7.9), hanging()).states[:, 1]) < 1e-15)
    big = run(db, np.full(50, 20.0), hanging())
    free = run([], np.full(50, 12.0), hanging())
    np.testing.assert_allclose(big.states, free.states, atol=1e-12)


def test_actuator_lag_builds_force_with_its_time_constant():
    r = run([make_effect('actuator_lag', tau=0.05)], np.full(40, 10.0), hanging())
    full = 10.0 * GAIN
    t_mid = r.t[:-1] + 0.005
    expected = full * (1 - np.exp(-t_mid / 0.05))
    np.testing.assert_allclose(r.force, expected, rtol=0.02)


def test_input_delay_shifts_the_response_by_its_dead_time():
    u = np.full(60, 10.0)
    delayed = run([make_effect('input_delay', delay=0.05)], u, hanging())
    free = run([], u, hanging())
    assert np.all(np.abs(delayed.states[:6, 1]) < 1e-15)
    assert delayed.states[7, 1] > 1e-3
    np.testing.assert_allclose(delayed.states[5:40, :2], free.states[:35, :2], atol=1e-12)


def test_belt_backlash_reading_stands_still_after_a_reversal():
    u = np.concatenate([np.full(30, 30.0), np.full(60, -30.0)])
    r = run([make_effect('belt_backlash', gap=0.004)], u, hanging())
    true_x, meas_x = r.states[:, 0], r.x
    assert np.max(np.abs(true_x - meas_x)) <= 0.002 + 1e-12
    turn = int(np.argmax(true_x))
    flat = np.flatnonzero(np.diff(meas_x[turn:]) == 0.0)
    assert len(flat) >= 2 and np.abs(true_x[turn] - true_x[turn + flat[-1] + 1]) > 0.001


def test_encoder_quantization_reports_whole_counts():
    q = make_effect('encoder_quantization', cart_counts_per_m=1000.0, pole_counts_per_rev=2400.0)
    r = run([q], np.sin(np.arange(100) * 0.1) * 30, hanging(theta=math.pi - 0.2))
    np.testing.assert_allclose(r.x * 1000, np.round(r.x * 1000), atol=1e-9)
    counts = r.theta / (2 * math.pi / 2400)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.max(np.abs(r.theta - r.states[:, 2])) <= math.pi / 2400 + 1e-12


def test_a_delay_between_two_integration_steps_acts_continuously():
    """The delayed command switches inside an integration step (2.5 ms): that step gets the
    time-weighted force, so the cart's speed one period after a command step falls linearly with
    the delay (an impulse F (T - d)), not in 2.5 ms stairs (the earlier kernel gave 5.5 and 7 ms the
    same response; a fit could not resolve a delay between its steps)."""
    u = np.concatenate([np.zeros(3), np.full(3, 20.0)])
    delays = np.linspace(5.0e-3, 7.5e-3, 11)
    v = np.array([run([make_effect('input_delay', delay=d)], u, hanging()).states[4, 1] for d in delays])
    assert np.all(np.diff(v) < 0)
    line = np.polyval(np.polyfit(delays, v, 1), delays)
    assert np.max(np.abs(v - line)) < 0.01 * (v[0] - v[-1])


def test_a_pole_angle_offset_shifts_the_angle_reading_only():
    """Output effect: the encoder reads the true angle plus the offset (before quantisation);
    the motion and the cart reading are those of the plant without it."""
    u = np.r_[np.full(50, 8.0), np.full(50, -8.0)]
    x0 = hanging()
    plain = run([], u, x0)
    off = run([make_effect('pole_angle_offset', offset=0.05)], u, x0)
    np.testing.assert_array_equal(off.states, plain.states)
    np.testing.assert_allclose(off.measured[:, 2], plain.measured[:, 2] + 0.05, atol=1e-12)
    np.testing.assert_array_equal(off.measured[:, 0], plain.measured[:, 0])
    with pytest.raises(EffectError, match='outside'):
        make_effect('pole_angle_offset', offset=0.5)


def test_an_asymmetric_drive_pushes_harder_one_way():
    """actuator_asymmetry 0.25: a +8 % pulse from rest gives 1.25 x the nominal force, a -8 % pulse
    0.75 x (the kernel's mean force per period, Fout), the motion follows; nought is the plant
    without it, bit for bit; the catalog refuses a gain difference of 100 % or more."""
    u = np.r_[np.full(20, 8.0), np.zeros(20), np.full(20, -8.0)]
    x0 = hanging()
    plain = run([], u, x0)
    asym = run([make_effect('actuator_asymmetry', asym=0.25)], u, x0)
    gain = BASE.actuator.gain
    np.testing.assert_allclose(asym.force[:20], 1.25 * 8.0 * gain, rtol=1e-12)
    np.testing.assert_allclose(asym.force[40:], -0.75 * 8.0 * gain, rtol=1e-12)
    np.testing.assert_allclose(plain.force[:20], 8.0 * gain, rtol=1e-12)
    assert asym.states[20, 1] > 1.2 * plain.states[20, 1] > 0
    np.testing.assert_array_equal(run([make_effect('actuator_asymmetry', asym=0.0)], u, x0).states, plain.states)
    with pytest.raises(EffectError, match='outside'):
        make_effect('actuator_asymmetry', asym=1.0)


def test_a_cables_pull_draws_the_cart_back_to_where_it_is_nil():
    """cart_spring k = 4 N/m, x0 = 0.40 m: released at rest 0.10 m right of x0 (pole hanging,
    motor off) the cart starts toward x0 with the acceleration of the linearisation's stiffness
    (within 1 % over the first 20 ms), and released at x0 it stays put (to float rounding); k = 0 is the plant
    without it, bit for bit; the linearisation's A[1, 0] is the stiffness over the effective mass."""
    from pend_plant.linearize import linearize
    spring = make_effect('cart_spring', k=4.0, x0=0.40)
    u = np.zeros(2)
    r = run([spring], u, np.array([0.50, 0.0, math.pi, 0.0]))
    A, _ = linearize(BASE.with_effects(spring))
    assert A[1, 0] < 0
    a_lin = A[1, 0] * 0.10
    assert abs(r.states[2, 1] / (a_lin * 0.02) - 1) < 0.01, (r.states[2, 1], a_lin * 0.02)
    # (at math.pi the hanging pole's gravity torque is m g l sin(math.pi) = 1e-17 N m, not nought)
    still = run([spring], u, np.array([0.40, 0.0, math.pi, 0.0]))
    assert np.all(np.abs(still.states[:, 1]) < 1e-15)
    plain = run([], u, np.array([0.50, 0.0, math.pi, 0.0]))
    np.testing.assert_array_equal(run([make_effect('cart_spring', k=0.0, x0=0.4)], u,
                                      np.array([0.50, 0.0, math.pi, 0.0])).states, plain.states)
    np.testing.assert_array_equal(linearize(BASE.with_effects(make_effect('cart_spring', k=0.0)))[0], linearize(BASE)[0])


def test_a_tilted_rail_holds_the_pole_vertical_and_pulls_the_cart_downhill():
    """rail_tilt alpha = 1.5 deg: at theta = alpha (vertical) with (M + m) g sin(alpha) of drive
    uphill nothing moves (to float rounding, over 1 s); without the drive the cart starts downhill
    and the pole swings toward the rail's normal, with the accelerations of the equations of motion
    under the slope's pull (within 0.1 % over the first 10 ms: the pole's own fall
    from vertical adds 0.2 % by 20 ms); alpha = 0 is the plant without it,
    bit for bit."""
    alpha = math.radians(1.5)
    tilt = make_effect('rail_tilt', alpha=alpha)
    hold = MASS * BASE.plant.gravity * math.sin(alpha) / GAIN
    start = np.array([0.0, 0.0, alpha, 0.0])
    held = run([tilt], np.full(100, hold), start)
    assert np.max(np.abs(held.states - start)) < 1e-12
    free = run([tilt], np.zeros(2), start)
    p = BASE.plant
    J, ml = p.pole_inertia + p.pole_mass * p.pole_com_distance ** 2, p.pole_mass * p.pole_com_distance
    xdd = -MASS * p.gravity * math.sin(alpha) * J / (MASS * J - (ml * math.cos(alpha)) ** 2)
    assert free.states[1, 1] / 0.01 == pytest.approx(xdd, rel=1e-3)
    assert free.states[1, 3] / 0.01 == pytest.approx(-ml * math.cos(alpha) * xdd / J, rel=1e-3)
    plain = run([], np.full(50, 1.0), hanging(0.1))
    np.testing.assert_array_equal(run([make_effect('rail_tilt', alpha=0.0)], np.full(50, 1.0),
                                      hanging(0.1)).states, plain.states)
