"""The independent generators' own physics (labsim): plain pytest, no ROS, a few seconds each."""
import math

import numpy as np
import pytest

from labsim import bullet, hybrid, lab, mujoco_engine, realise

SWING = np.array([0.4, 0.0, 2.5, 0.0])      # released 37 deg from hanging, cart free


def _run(engine, n, F=0.0):
    out = []
    for _ in range(n):
        out.append(engine.advance([(lab.TS, F)]))
    return np.array(out)


@pytest.mark.parametrize('factory, rel', [(hybrid.factory, 1e-8), (bullet.factory, 1e-3),
                                          (mujoco_engine.factory, 1e-3)], ids=['hybrid', 'bullet', 'mujoco'])
def test_energy_is_conserved_without_friction(factory, rel):
    e = factory(lab.Mechanics({}), SWING.copy(), 0.0)
    E0 = e.energy()
    traj = _run(e, 300)
    assert np.ptp(traj[:, 2]) > 1.0             # it swings
    swing = lab.m * lab.g * lab.l * (1 - math.cos(SWING[2]))
    assert abs(e.energy() - E0) < rel * swing


@pytest.mark.parametrize('factory', [bullet.factory, mujoco_engine.factory], ids=['bullet', 'mujoco'])
def test_hybrid_and_another_engine_agree_on_a_frictionless_free_swing(factory):
    a = _run(hybrid.factory(lab.Mechanics({}), SWING.copy(), 0.0), 200)
    b = _run(factory(lab.Mechanics({}), SWING.copy(), 0.0), 200)
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 5e-3      # rad, over 2 s (two periods)
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 1e-4      # m


HANGING = np.array([0.4, 0.0, math.pi, 0.0])


def test_cart_below_breakaway_stays_stuck_exactly_and_slides_above_it():
    mech = lab.Mechanics({'cart_coulomb': {'b_c': 0.5}})
    e = hybrid.factory(mech, HANGING.copy(), 0.0)
    traj = _run(e, 100, F=0.49)
    assert np.all(traj[:, 0] == HANGING[0]) and np.all(traj[:, 1] == 0.0)
    # above breakaway it starts to slide at once
    traj = _run(e, 10, F=0.8)
    assert traj[-1, 1] > 0.0 and traj[-1, 0] > HANGING[0]
    # bullet: its velocity motor holds the cart (to the solver's accuracy)
    b = bullet.factory(mech, HANGING.copy(), 0.0)
    traj = _run(b, 100, F=0.49)
    assert np.max(np.abs(traj[:, 0] - HANGING[0])) < 1e-6
    traj = _run(b, 10, F=0.8)
    assert traj[-1, 0] - HANGING[0] > 1e-4
    # MuJoCo: its frictionloss is a soft constraint, so the cart creeps below breakaway; it still
    # holds it to under 1 % of where the same force would take it in 1 s without friction
    c = mujoco_engine.factory(mech, HANGING.copy(), 0.0)
    free = _run(mujoco_engine.factory(lab.Mechanics({}), HANGING.copy(), 0.0), 100, F=0.49)
    traj = _run(c, 100, F=0.49)
    assert np.max(np.abs(traj[:, 0] - HANGING[0])) < 0.01 * (free[-1, 0] - HANGING[0])
    traj = _run(c, 10, F=0.8)
    assert traj[-1, 0] - HANGING[0] > 1e-4


def test_stuck_cart_slips_exactly_at_breakaway_with_stribeck():
    """Breakaway of Coulomb + Stribeck excess is b_c + b_s; a force between b_c and b_c + b_s
    cannot start the cart, one just above it does."""
    mech = lab.Mechanics({'cart_coulomb': {'b_c': 0.2}, 'cart_stribeck': {'b_s': 0.3, 'eta_s': 0.02}})
    e = hybrid.factory(mech, HANGING.copy(), 0.0)
    traj = _run(e, 50, F=0.49)
    assert np.all(traj[:, 1] == 0.0)
    traj = _run(e, 20, F=0.51)
    assert traj[-1, 1] > 0.0


def test_pole_below_breakaway_stays_stuck_exactly():
    th = 0.05       # gravity torque m g l sin(0.05) = 3.8 mN m < 5 mN m
    e = hybrid.factory(lab.Mechanics({'pole_coulomb': {'b_c': 5e-3}}), np.array([0.4, 0.0, th, 0.0]), 0.0)
    traj = _run(e, 100)
    assert np.all(traj[:, 2] == th) and np.all(traj[:, 3] == 0.0)
    e = hybrid.factory(lab.Mechanics({'pole_coulomb': {'b_c': 3e-3}}), np.array([0.4, 0.0, th, 0.0]), 0.0)
    traj = _run(e, 30)
    assert traj[-1, 2] > th + 1e-3       # above breakaway it falls


def test_input_delay_any_value_splits_the_held_command():
    u = [1.0, 2.0, 3.0, 4.0]
    assert lab.delayed_pieces(u, 3, 0.0) == [(lab.TS, 4.0)]
    assert lab.delayed_pieces(u, 3, 0.02) == [(lab.TS, 2.0)]
    pieces = lab.delayed_pieces(u, 3, 0.013)
    assert [p[1] for p in pieces] == [2.0, 3.0] and pieces[0][0] == pytest.approx(0.003)
    assert sum(p[0] for p in pieces) == pytest.approx(lab.TS)
    assert lab.delayed_pieces(u, 0, 0.013) == [(pytest.approx(0.003), 0.0), (pytest.approx(0.007), 0.0)]


def test_nominal_lqr_is_stable_and_balances_the_plant():
    K = lab.lqr_gain([200, 1, 100, 1], 0.05 * lab.MODEL_GAIN ** 2)
    Ad, Bd = lab.zoh(*lab.linearisation())
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))) < 1.0
    n = 500
    sp = np.r_[np.full(250, 0.35), np.full(250, 0.5)]
    for fac in (hybrid.factory, bullet.factory, mujoco_engine.factory):
        res = lab.run_experiment(fac, {}, gain=lab.MODEL_GAIN, K=K, excitation=np.zeros(n), setpoints=sp,
                                 x0=0.35, theta0=0.03, duration=n * lab.TS)
        assert np.max(np.abs(res['true'][:, 2])) < 0.1
        assert abs(res['true'][-1, 0] - 0.5) < 0.02         # reached the new set-point


def test_draws_are_reproducible_and_within_their_ranges():
    for eff in realise.EFFECTS:
        d1, d2 = realise.draw(eff, 5), realise.draw(eff, 5)
        assert d1 == d2
        assert 0.08 <= d1['gain'] <= 0.3
        for name, (law, lo, hi) in realise.RANGES[eff].items():
            v = abs(d1['params'][name])
            if law == 'Fdrive':
                v /= d1['gain'] * d1['excitation_rms_pct']
            assert lo <= v <= hi
    assert realise.draw('none', 5)['params'] == {}


@pytest.mark.parametrize('hidden', [{'pole_viscous': {'b_v': 2e-3}}, {'pole_coulomb': {'b_c': 4e-3}},
                                    {'pole_stribeck': {'b_s': 1e-2, 'eta_s': 1.0}}, {'cart_viscous': {'b_v': 4.0}}],
                         ids=lambda h: next(iter(h)))
def test_hybrid_and_bullet_agree_on_a_swing_with_friction(hidden):
    """Two friction methods (exact stick-slip events; PyBullet's velocity motor with a force limit,
    applied torques) give the same 3 s swing."""
    a = _run(hybrid.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    b = _run(bullet.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    free = _run(hybrid.factory(lab.Mechanics({}), SWING.copy(), 0.0), 300)
    assert np.max(np.abs(a[:, 2] - free[:, 2])) > 0.05     # the friction matters over these 3 s
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 5e-3


@pytest.mark.parametrize('hidden', [{'pole_viscous': {'b_v': 2e-3}}, {'cart_viscous': {'b_v': 4.0}},
                                    {'pole_air_drag': {'c_d': 2e-3}}, {'cart_spring': {'k': 4.0, 'x0': 0.3}},
                                    {'cart_bias_force': {'f_b': 0.3}}],
                         ids=lambda h: next(iter(h)))
def test_hybrid_and_mujoco_agree_on_a_swing_with_a_smooth_law(hidden):
    """MuJoCo's own joint damping and spring (integrated implicitly) and applied forces give the
    hybrid engine's 3 s swing."""
    a = _run(hybrid.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    b = _run(mujoco_engine.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    free = _run(hybrid.factory(lab.Mechanics({}), SWING.copy(), 0.0), 300)
    assert np.max(np.abs(a[:, :3:2] - free[:, :3:2])) > 0.01    # the law matters over these 3 s
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 5e-3
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 1e-3


def test_mujoco_dry_pivot_friction_brings_the_swing_to_rest_near_the_exact_one():
    """MuJoCo's soft frictionloss is not the exact set-valued law, but a Coulomb pivot swing
    stays within a tenth of what the friction changes (3 s against labsim's exact stick-slip)."""
    hidden = {'pole_coulomb': {'b_c': 4e-3}}
    a = _run(hybrid.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    b = _run(mujoco_engine.factory(lab.Mechanics(hidden), SWING.copy(), 0.0), 300)
    free = _run(hybrid.factory(lab.Mechanics({}), SWING.copy(), 0.0), 300)
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 0.1 * np.max(np.abs(a[:, 2] - free[:, 2]))


def test_an_off_nominal_draw_is_the_campaigns_draw_on_another_plant():
    """labsim.offnominal: reproducible; the value off within its factor range (cart mass only up);
    everything else the campaign's own draw of the same (effect, seed, engine)."""
    from labsim import offnominal
    for kind in ('nominal', 'effect'):
        lo, hi = offnominal.FACTORS[kind]
        for case in offnominal.cases(kind):
            d = offnominal.draw(kind, case, 7, 'hybrid')
            assert d == offnominal.draw(kind, case, 7, 'hybrid')
            f = d['plant_factor']
            assert lo - 1e-12 <= max(f, 1 / f) <= hi + 1e-12
            sym, nominal, dirs = offnominal.PLANT_VALUES[d['plant_value']]
            assert d['plant'] == {sym: pytest.approx(nominal * f)}
            if d['plant_value'] == 'cart_mass':
                assert f > 1
            same = realise.draw('none' if kind == 'nominal' else case, 7, 'hybrid')
            assert {k: v for k, v in d.items() if k in same} == same


def test_the_engines_run_the_plant_values_they_are_given():
    """A heavier pole (labsim.offnominal's ``plant``) changes the free swing in both engines alike."""
    def swing(factory_params):
        out = []
        for eng in (hybrid.HybridEngine, bullet.BulletEngine, mujoco_engine.MujocoEngine):
            e = eng(lab.Mechanics({}), np.array([0.4, 0.0, math.pi - 0.5, 0.0]), 0.0, factory_params)
            out.append([e.advance([(lab.TS, 0.0)])[2] for _ in range(60)][-1])
        return out
    nominal, heavy = swing(None), swing({'I': 2.5 * lab.I})
    for other in (1, 2):
        assert nominal[0] == pytest.approx(nominal[other], abs=2e-3)
        assert heavy[0] == pytest.approx(heavy[other], abs=2e-3)
    assert abs(heavy[0] - nominal[0]) > 0.05


def test_a_free_swing_starts_hanging_with_the_motor_off_and_is_loaded_whole(tmp_path):
    """labsim.swing: 3 runs of 20 s from the drawn deflections of the hanging rest, 0 % PWM; the
    loader keeps every sample (the balancing runs' angle cut does not apply); with pivot viscous
    friction the swing decays, without it it does not."""
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from labsim import swing
    amp = {}
    for effect in ('none', 'pole_viscous'):
        truth = swing.realise_swing(effect, 3, tmp_path / effect, 'hybrid')
        runs = select(load_runs(tmp_path / effect), THESIS_ANGLE_LIMIT_PCT)
        assert len(runs) == 3 and all(len(r) == 2000 and not np.any(r.u) for r in runs)
        for r, defl in zip(runs, truth['deflections']):
            assert r.theta[0] == pytest.approx(math.pi + defl, abs=5e-3)
        dev = np.abs(runs[0].theta - math.pi)
        amp[effect] = dev[-300:].max() / dev[:300].max()
    assert amp['none'] > 0.97 and amp['pole_viscous'] < 0.95


def test_a_pole_encoder_zero_off_upright_shifts_every_reading_and_the_lab_balances_on_it():
    """labsim's own angle offset (no pend_plant code): the reading is the true angle plus the
    offset to within a count. A plant at rest can only balance truly upright, so the controller
    settles there with the reading at the offset (and the cart off its set-point, where the
    feedback of both cancels)."""
    K = lab.lqr_gain([200, 1, 100, 1], 0.05 * lab.MODEL_GAIN ** 2)
    n, zero = 600, 0.03
    res = lab.run_experiment(hybrid.factory, {'pole_angle_offset': {'offset': zero}}, gain=lab.MODEL_GAIN,
                             K=K, excitation=np.zeros(n), setpoints=np.full(n, 0.4), x0=0.4,
                             duration=n * lab.TS)
    count = 2 * np.pi / lab.POLE_COUNTS_PER_REV
    assert np.max(np.abs(res['theta'] - res['true'][:, 2] - zero)) <= count
    assert abs(np.mean(res['true'][-200:, 2])) < 0.2 * zero
    assert abs(np.mean(res['theta'][-200:]) - zero) < 0.2 * zero


def test_an_asymmetric_drive_in_the_lab_pushes_harder_one_way():
    """labsim's own actuator asymmetry (no pend_plant code): from rest, with no feedback, equal +
    and - command pulses of 0.1 s give cart speeds in the ratio (1 + asym) / (1 - asym) (the
    pole's lean, under 0.1 rad by then, couples a little back: within 5 %); with asym 0 the two are
    mirror images and the run is the lab's without the effect, bit for bit."""
    n = 12
    u = np.r_[np.full(10, 10.0), np.zeros(n - 10)]

    def true(hidden, sign):
        return lab.run_experiment(hybrid.factory, hidden, gain=lab.MODEL_GAIN, K=np.zeros((1, 4)),
                                  excitation=sign * u, setpoints=np.full(n, 0.4), x0=0.4,
                                  duration=n * lab.TS)['true']
    up, down = true({'actuator_asymmetry': {'asym': 0.3}}, 1), true({'actuator_asymmetry': {'asym': 0.3}}, -1)
    ratio = up[10, 1] / -down[10, 1]
    assert abs(ratio / (1.3 / 0.7) - 1) < 0.05, ratio
    up0, down0 = true({'actuator_asymmetry': {'asym': 0.0}}, 1), true({'actuator_asymmetry': {'asym': 0.0}}, -1)
    np.testing.assert_allclose(up0[:, 1], -down0[:, 1], rtol=1e-9, atol=1e-12)
    assert np.array_equal(up0, true({}, 1))


def test_a_cables_pull_in_the_lab_draws_the_cart_toward_where_it_is_nil():
    """labsim's own cable pull (no pend_plant code): released at rest 5 cm right of x0 with no
    command, the cart accelerates toward x0 at k d / M_eff (M_eff = (M + m) - (m l)^2 / (I + m l^2),
    the upright pole's share), within 2 % after 50 ms; at x0 it stays put."""
    n, k, x0 = 6, 4.0, 0.40
    def true(start):
        return lab.run_experiment(hybrid.factory, {'cart_spring': {'k': k, 'x0': x0}}, gain=lab.MODEL_GAIN,
                                  K=np.zeros((1, 4)), excitation=np.zeros(n), setpoints=np.full(n, start),
                                  x0=start, duration=n * lab.TS)['true']
    moved = true(x0 + 0.05)
    J = lab.I + lab.m * lab.l ** 2
    m_eff = (lab.M + lab.m) - (lab.m * lab.l) ** 2 / J
    expected = -k * 0.05 / m_eff * 0.05
    assert abs(moved[5, 1] / expected - 1) < 0.02, (moved[5, 1], expected)
    assert np.all(true(x0)[:, 1] == 0.0)


def test_mujocos_default_friction_pushes_a_hard_braked_cart_on_and_its_hard_one_does_not():
    """MuJoCo's frictionloss is a constraint toward a reference acceleration -v / (dmax tc / 2),
    bounded by its level: at 5 cm/s with 5 N of braking (7 m/s^2, more than the default reference
    of 5.3 m/s^2) its default friction pushes the cart on with the full 0.5 N, where Coulomb
    friction (and the hard constraint's reference of 53 m/s^2) resists with it."""
    moving = np.array([0.4, 0.05, math.pi, 0.0])
    mech = lab.Mechanics({'cart_coulomb': {'b_c': 0.5}})
    soft, hard = mujoco_engine.MujocoEngine(mech, moving.copy()), mujoco_engine.HardFrictionMujocoEngine(mech, moving.copy())
    for eng, sign in ((soft, 1.0), (hard, -1.0)):
        eng.advance([(1e-3, -5.0)])
        assert eng.state()[1] > 0.0                              # still moving forward
        assert eng.data.qfrc_constraint[0] == pytest.approx(sign * 0.5, rel=1e-6)
    # braked gently, both resist the motion
    for eng in (mujoco_engine.MujocoEngine(mech, moving.copy()), mujoco_engine.HardFrictionMujocoEngine(mech, moving.copy())):
        eng.advance([(1e-3, -1.0)])
        assert eng.data.qfrc_constraint[0] == pytest.approx(-0.5, rel=1e-6)


def test_sizes_beyond_the_ranges_start_where_the_ranges_end():
    wide = realise.ranges(3.0)
    assert realise.ranges() is realise.RANGES          # not set: the campaign's own ranges
    for eff, ps in realise.RANGES.items():
        name = next(iter(ps))
        law, lo, hi = ps[name]
        blaw, blo, bhi = wide[eff][name]
        assert blaw == law
        if eff == 'encoder_quantization':               # coarser: fewer counts
            assert all(wide[eff][n] == (l_, a / 3.0, a) for n, (l_, a, b) in ps.items())
        else:
            assert blo == hi and hi < bhi <= 3.0 * hi + 1e-12
            assert all(wide[eff][n] == ps[n] for n in list(ps)[1:])    # a Stribeck speed, x0 kept
    assert wide['actuator_asymmetry']['asym'][2] == 0.6                 # the catalog's bound
    old = realise.BEYOND
    try:
        realise.BEYOND = 3.0
        d = realise.draw('cart_viscous', 5)
    finally:
        realise.BEYOND = old
    assert d['beyond'] == 3.0 and 4.0 <= d['params']['b_v'] <= 12.0
    assert 'beyond' not in realise.draw('cart_viscous', 5)


@pytest.mark.parametrize('engine', [hybrid.HybridEngine, bullet.BulletEngine, mujoco_engine.MujocoEngine],
                         ids=['hybrid', 'bullet', 'mujoco'])
def test_a_tilted_rail_balances_the_pole_vertical_and_pulls_the_cart_downhill(engine):
    """labsim.tilt's stand: at theta = tilt (vertical) with (M + m) g sin(tilt) uphill everything
    stays put; without that force cart and pole run downhill as the hybrid's equations say."""
    tilt = math.radians(1.5)
    p = {'tilt': tilt}
    hold = (lab.M + lab.m) * lab.g * math.sin(tilt)
    start = np.array([0.4, 0.0, tilt, 0.0])
    held = _run(engine(lab.Mechanics({}), start.copy(), 0.0, p), 30, hold)
    assert np.max(np.abs(held - start)) < 1e-9
    free = _run(engine(lab.Mechanics({}), start.copy(), 0.0, p), 30)
    exact = _run(hybrid.HybridEngine(lab.Mechanics({}), start.copy(), 0.0, p), 30)
    assert free[-1, 0] < 0.4 - 0.01                      # m: downhill, toward -x
    assert np.max(np.abs(free - exact)) < 1e-4
    level = _run(engine(lab.Mechanics({}), start.copy(), 0.0, None), 30, hold)
    assert level[-1, 0] > 0.4 + 0.01                     # the same push on a level rail moves it
    assert lab.plant_values()['tilt'] == 0.0


def test_a_tilted_stand_is_the_campaigns_none_draw_with_the_tilt_and_its_two_laws():
    from labsim import tilt
    for seed in range(20):
        d = tilt.draw(seed, 'hybrid')
        base = realise.draw('none', seed, 'hybrid')
        assert {k: v for k, v in d.items() if k not in ('case', 'plant', 'tilt')} == base
        assert tilt.TILT_DEG[0] <= abs(math.degrees(d['tilt'])) <= tilt.TILT_DEG[1]
        assert d['plant'] == {'tilt': d['tilt']}
    _, lo, hi = realise.RANGES['rail_tilt']['alpha']
    assert (math.radians(tilt.TILT_DEG[0]), math.radians(tilt.TILT_DEG[1])) == pytest.approx((lo, hi))
    eq = tilt.equivalents(math.radians(1.0))
    assert eq['pole_angle_offset.offset'] == pytest.approx(0.017453, rel=1e-4)
    assert eq['cart_bias_force.f_b'] == pytest.approx(-(lab.M + lab.m) * lab.g * 0.017452, rel=1e-4)


def test_a_rail_tilt_draw_stands_the_lab_on_a_slope_and_it_balances_vertical():
    """The campaign's ``rail_tilt`` (realise.experiment turns the engine's gravity): the pole
    balances where it reads the tilt and the loop pushes uphill with (M + m) g sin(alpha), on
    average over a run (within 10 %)."""
    d = dict(realise.draw('rail_tilt', 3, 'hybrid'), params={'alpha': 0.03})
    res = realise.experiment(d, 0)
    push = (lab.M + lab.m) * lab.g * math.sin(0.03)
    assert np.mean(res['theta']) == pytest.approx(0.03, rel=0.1)
    assert np.mean(res['u']) * d['gain'] == pytest.approx(push, rel=0.1)
