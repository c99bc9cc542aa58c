"""Loader: thesis CSV files, rosbag2 bags (MCAP and sqlite3), errors, unwrap, the thesis cut."""
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pend_id.data import THESIS_ANGLE_LIMIT_PCT, DataError, load_runs, select
from pend_plant.units import RAIL_LENGTH_M

REPO = Path(__file__).resolve().parents[3]
DATA = REPO / 'data' / 'tcc_identification'


def write_csv(path, rows, header='t_ms,pwm_pct,x_pct,theta_pct'):
    path.write_text(header + '\n' + '\n'.join(','.join(str(v) for v in r) for r in rows) + '\n')
    return path


def good_rows(n=20):
    return [(10 * k, 5.0 * (-1) ** k, 50.0 + 0.1 * k, 0.5 * k) for k in range(n)]


def test_thesis_folder_loads_28_runs_in_si():
    runs = load_runs(DATA)
    assert len(runs) == 28
    r = runs[0]
    assert r.name == 'exp01_Planilha1' and r.Ts == pytest.approx(0.01)
    first = DATA.joinpath('exp01_Planilha1.csv').read_text().splitlines()[1].split(',')
    assert r.t[0] == 0.0 and r.u[0] == float(first[1])
    assert r.x[0] == pytest.approx(float(first[2]) / 100 * RAIL_LENGTH_M)
    assert r.setpoint is None and r.source.endswith('exp01_Planilha1.csv')
    assert all(len(r.t) == len(r.u) == len(r.x) == len(r.theta) for r in runs)


def test_csv_single_file_and_setpoint(tmp_path):
    rows = [r + (25.0,) for r in good_rows()]
    p = write_csv(tmp_path / 'a.csv', rows, 't_ms,pwm_pct,x_pct,theta_pct,x_setpoint_pct')
    (run,) = load_runs(p)
    assert run.setpoint == pytest.approx(np.full(20, 0.25 * RAIL_LENGTH_M))
    assert run.theta[2] == pytest.approx(1.0 / 100 * math.pi)       # 1 % of 180 deg
    assert run.t[-1] == pytest.approx(0.19)


def test_wrapped_angle_is_unwrapped(tmp_path):
    theta = [90, 95, 99, -99, -95, -90, -85, -80, -75, -70, -65, -60]   # through the bottom, +x side
    rows = [(10 * k, 0, 50, th) for k, th in enumerate(theta)]
    (run,) = load_runs(write_csv(tmp_path / 'w.csv', rows))
    assert np.all(np.diff(run.theta) > 0)
    assert run.theta[-1] == pytest.approx(math.pi * 140 / 100)


@pytest.mark.parametrize('case, words', [
    ('missing', ['missing column', 'theta_pct']),
    ('nonuniform', ['non-uniform time', 'sample 6 (t = 0.065 s)']),
    ('nan', ['NaN', 'x_pct', 'data row 4']),
    ('few', ['too few samples', '5', '10 needed']),
])
def test_csv_errors(tmp_path, case, words):
    rows = good_rows()
    header = 't_ms,pwm_pct,x_pct,theta_pct'
    if case == 'missing':
        rows, header = [r[:3] for r in rows], 't_ms,pwm_pct,x_pct'
    elif case == 'nonuniform':
        rows = [(t + (5 if k > 5 else 0), *rest) for k, (t, *rest) in enumerate(rows)]
    elif case == 'nan':
        rows[3] = (30, 5.0, 'nan', 0.0)
    elif case == 'few':
        rows = rows[:5]
    p = write_csv(tmp_path / f'{case}.csv', rows, header)
    with pytest.raises(DataError) as err:
        load_runs(p)
    msg = str(err.value)
    assert str(p) in msg
    for w in words:
        assert w in msg


@pytest.mark.parametrize('sep', [';', '\t'])
def test_csv_saved_by_a_spreadsheet_with_decimal_commas(tmp_path, sep):
    """A spreadsheet in a pt-BR (or de, fr) locale saves ';'-separated fields with decimal commas,
    a tab-separated export has tabs (and a byte-order mark): the same run as the plain CSV."""
    plain = load_runs(write_csv(tmp_path / 'plain.csv', good_rows()))[0]
    lines = [sep.join(str(v).replace('.', ',') for v in r) for r in good_rows()]
    p = tmp_path / 'sheet.csv'
    p.write_text('\ufeff' + sep.join(['t_ms', 'pwm_pct', 'x_pct', 'theta_pct']) + '\n' + '\n'.join(lines) + '\n',
                 encoding='utf-8')
    (run,) = load_runs(p)
    for name in ('t', 'u', 'x', 'theta'):
        assert getattr(run, name) == pytest.approx(getattr(plain, name))


def test_csv_with_a_loggers_real_timing_is_put_on_its_grid(tmp_path):
    """What a PC logging a firmware's serial lines writes: integer ``millis()`` stamps stepping 9-11 ms
    around a 10 ms period that runs 300 ppm slow, two lost lines (filled: positions interpolated,
    the command held from the row before) and one line written twice (dropped). One run on the
    fitted grid, every sample where it belongs; the ``loading`` note says what was repaired."""
    rng = np.random.default_rng(3)
    n = 400
    stamps = np.rint(np.arange(n) * 10.003 + rng.uniform(-1.4, 1.4, n)).astype(int)
    rows = [(int(stamps[k]), float(k % 7), 40.0 + 0.05 * k, 0.01 * k) for k in range(n)]
    lost = {57, 58, 301}
    kept = [r for k, r in enumerate(rows) if k not in lost]
    kept.insert(200, kept[199])                                   # the logger wrote line 199 twice
    (run,) = load_runs(write_csv(tmp_path / 'log.csv', kept))
    assert len(run) == n and run.Ts == pytest.approx(0.010003, abs=2e-6)
    assert run.t == pytest.approx(np.arange(n) * run.Ts)
    assert run.x == pytest.approx((40.0 + 0.05 * np.arange(n)) / 100 * RAIL_LENGTH_M)
    assert run.theta == pytest.approx(0.01 * np.arange(n) / 100 * math.pi)
    held = np.array([float(k % 7) for k in range(n)])
    held[[57, 58, 301]] = held[[56, 56, 300]]                      # the row before holds its command
    assert run.u == pytest.approx(held)
    assert list(np.flatnonzero(run.u_lost)) == [57, 58, 301]        # not what drove the plant there
    for words in ('uniform grid of Ts = 0.0100', '3 lost sample(s) filled', '1 duplicated row(s) dropped'):
        assert words in run.loading


def test_csv_split_at_a_long_gap_and_an_arm_log_too(tmp_path):
    """More than MAX_FILL (2) lost lines in a row: the file's runs are the stretches on either side,
    ``name#1`` and ``name#2``, each from t = 0; an arm log follows the same rule. A log uniform to
    5 % is one run at its own times with nothing to say."""
    rows = [(10 * k, 1.0, 50.0, 0.0) for k in range(60) if not 20 <= k < 25]
    runs = load_runs(write_csv(tmp_path / 'cart.csv', rows))
    assert [r.name for r in runs] == ['cart#1', 'cart#2'] and [len(r) for r in runs] == [20, 35]
    assert runs[1].t[0] == 0.0 and 'split at 1 gap(s)' in runs[0].loading
    arm = [(10 * k, 2.0, 0.1 * k) for k in range(60) if not 30 <= k < 34]
    runs = load_runs(write_csv(tmp_path / 'arm.csv', arm, 't_ms,voltage_v,theta_deg'))
    assert [r.name for r in runs] == ['arm#1', 'arm#2'] and {r.plant for r in runs} == {'arm'}
    assert runs[1].theta[0] == pytest.approx(math.radians(3.4))
    (run,) = load_runs(write_csv(tmp_path / 'plain.csv', good_rows()))
    assert run.loading == '' and run.t[-1] == pytest.approx(0.19)


def test_select_cuts_at_first_excursion():
    runs = load_runs(DATA)
    cut = select(runs)
    assert THESIS_ANGLE_LIMIT_PCT == pytest.approx(18.64, abs=0.005)
    lim = THESIS_ANGLE_LIMIT_PCT / 100 * math.pi
    for r in cut:
        full = next(f for f in runs if f.name == r.name)
        assert np.all(np.abs(r.theta) <= lim)
        if len(r) < len(full):
            assert abs(full.theta[len(r)]) > lim


def test_select_keeps_a_run_that_starts_hanging_whole():
    """A free swing of the hanging pole (theta near 180 deg from the first sample) is not a
    balancing run that fell: the angle cut would drop all of it; it is kept whole. A balancing run
    beside it is still cut."""
    from dataclasses import replace
    up = load_runs(DATA)[0]
    n = len(up)
    hanging = replace(up, name='swing', theta=np.pi - 0.5 * np.cos(np.linspace(0, 60, n)))
    fell = replace(up, name='fell', theta=np.linspace(0.0, 1.5, n))
    out = {r.name: r for r in select([hanging, fell])}
    assert len(out['swing']) == n
    assert len(out['fell']) < n and np.all(np.abs(out['fell'].theta) <= THESIS_ANGLE_LIMIT_PCT / 100 * math.pi)


# ------------------------------------------------------------------------- bags

TS = get_typestore(Stores.ROS2_JAZZY)
PWM_LABEL = 0.1
"""write_bag's command answering state k is PWM_LABEL * k % (a label that stays within the drive's
+-100 % for up to 1000 states: the loader clips commands beyond it)."""


def write_bag(path, storage, n=30, topics=('joint_states', '/pwm_cmd', 'setpoint'), with_messages=True,
              skip=(), jitter_at=None, stamps=None, joints=('pole', 'cart'), glitch_at=None):
    JointState = TS.types['sensor_msgs/msg/JointState']
    Header = TS.types['std_msgs/msg/Header']
    Time = TS.types['builtin_interfaces/msg/Time']
    Float64 = TS.types['std_msgs/msg/Float64']
    t0 = 1_700_000_000_000_000_000
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic in topics:
            typ = JointState.__msgtype__ if 'joint' in topic else Float64.__msgtype__
            conns[topic.rsplit('/', 1)[-1]] = w.add_connection(topic, typ, typestore=TS)
        if not with_messages:
            return
        for k in range(n):
            stamp = t0 + (stamps[k] if stamps else k * 10_000_000) + (3_000_000 if k == jitter_at else 0)
            if 'joint_states' in conns and k not in skip:
                msg = JointState(Header(Time(stamp // 10**9, stamp % 10**9), 'base'), list(joints),
                                 np.array([0.01 * k, 0.3 + 0.001 * k + (0.2 if k == glitch_at else 0.0)]),
                                 np.array([1.0, 0.1]), np.array([]))
                w.write(conns['joint_states'], stamp + 100_000, TS.serialize_cdr(msg, JointState.__msgtype__))
            if 'pwm_cmd' in conns:     # the reply to state k, 2 ms after it
                w.write(conns['pwm_cmd'], stamp + 2_000_000,
                        TS.serialize_cdr(Float64(PWM_LABEL * k), Float64.__msgtype__))
            if 'setpoint' in conns and k % 10 == 0:
                w.write(conns['setpoint'], stamp + 3_000_000,
                        TS.serialize_cdr(Float64(0.1 * k), Float64.__msgtype__))


@pytest.mark.parametrize('storage, ext', [(StoragePlugin.MCAP, '.mcap'), (StoragePlugin.SQLITE3, '.db3')])
def test_bag_both_storages(tmp_path, storage, ext):
    bag = tmp_path / 'bag'
    write_bag(bag, storage)
    for path in (bag, next(bag.glob('*' + ext))):
        (run,) = load_runs(path)
        assert len(run) == 30 and run.Ts == pytest.approx(0.01)
        assert run.x == pytest.approx(0.3 + 0.001 * np.arange(30))
        assert run.theta == pytest.approx(0.01 * np.arange(30))
        assert run.u == pytest.approx(PWM_LABEL * np.arange(30.0))      # command k answers state k
        assert run.setpoint == pytest.approx(0.1 * 10 * (np.arange(30) // 10))
        assert run.t[0] == 0.0


def test_bag_with_a_glitch_of_the_cart_reading_is_repaired_and_says_so(tmp_path):
    # the loader's glitch check (pend_id.data.glitches) on a bag: the cart reads 0.2 m off for one sample
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, glitch_at=15)
    (run,) = load_runs(tmp_path / 'bag')
    assert run.x == pytest.approx(0.3 + 0.001 * np.arange(30))
    assert 'bag: 1 one-sample glitch(es) of x repaired' in run.loading and 't = 0.150 s (+200 mm)' in run.loading


def test_bag_of_another_simulator_under_a_namespace_with_its_own_joint_names(tmp_path):
    """A cart-pole model of another simulator recorded under a namespace: /cartpole/joint_states
    with joints 'pendulum_joint' and 'slider_to_cart', /cartpole/pwm_cmd. The same run as with
    this project's names, the mapping in the run's ``loading`` note; two plants in one bag, or a
    joint two names could be, are errors naming them."""
    write_bag(tmp_path / 'plain', StoragePlugin.MCAP)
    (plain,) = load_runs(tmp_path / 'plain')
    write_bag(tmp_path / 'other', StoragePlugin.MCAP, joints=('pendulum_joint', 'slider_to_cart'),
              topics=('/cartpole/joint_states', '/cartpole/pwm_cmd', '/cartpole/setpoint'))
    (run,) = load_runs(tmp_path / 'other')
    for name in ('t', 'u', 'x', 'theta', 'setpoint'):
        assert getattr(run, name) == pytest.approx(getattr(plain, name))
    assert 'topics /cartpole/joint_states, /cartpole/pwm_cmd, /cartpole/setpoint' in run.loading
    assert "joints 'slider_to_cart' as cart, 'pendulum_joint' as pole" in run.loading
    write_bag(tmp_path / 'two', StoragePlugin.MCAP, topics=('/a/joint_states', '/b/joint_states', '/a/pwm_cmd'))
    with pytest.raises(DataError, match='several topics named joint_states: /a/joint_states, /b/joint_states'):
        load_runs(tmp_path / 'two')
    write_bag(tmp_path / 'amb', StoragePlugin.MCAP, joints=('pole', 'cart_left', 'cart_right'))
    with pytest.raises(DataError, match="without joint 'cart'"):
        load_runs(tmp_path / 'amb')


def test_folder_of_bags(tmp_path):
    write_bag(tmp_path / 'b1', StoragePlugin.MCAP)
    write_bag(tmp_path / 'b2', StoragePlugin.SQLITE3)
    assert [r.name for r in load_runs(tmp_path)] == ['b1', 'b2']


def test_bag_missing_topic(tmp_path):
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, topics=('joint_states',))
    with pytest.raises(DataError, match='missing topic pwm_cmd') as err:
        load_runs(tmp_path / 'bag')
    assert str(tmp_path / 'bag') in str(err.value)


def test_bag_empty(tmp_path):
    write_bag(tmp_path / 'bag', StoragePlugin.SQLITE3, with_messages=False)
    with pytest.raises(DataError, match='empty bag'):
        load_runs(tmp_path / 'bag')


def test_bag_too_few_samples(tmp_path):
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=4)
    with pytest.raises(DataError, match='too few samples: 4'):
        load_runs(tmp_path / 'bag')


def test_bag_with_lost_states_is_split_at_the_gaps(tmp_path):
    """A live recording that lost states: a gap of more than MAX_FILL (2) samples splits it into
    segments, each uniform; a single lost sample (35) is filled."""
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=40, skip=(12, 13, 14, 35))
    runs = load_runs(tmp_path / 'bag')
    assert [r.name for r in runs] == ['bag#1', 'bag#2']
    first, second = runs
    assert len(first) == 12 and len(second) == 25 and second.t[0] == 0.0
    assert second.x == pytest.approx(0.3 + 0.001 * np.arange(15, 40))
    assert second.u == pytest.approx(PWM_LABEL * np.arange(15.0, 40.0))   # commands stay with their states
    assert first.Ts == second.Ts == pytest.approx(0.01)


def test_bag_with_real_timing_jitter_drops_and_drift_is_accepted(tmp_path):
    """What a bridge on a real plant records: stamps jittering (+-2 ms of 10), lost frames, a
    firmware clock 500 ppm fast. One run on the fitted grid; the fitted Ts shows the drift."""
    rng = np.random.default_rng(5)
    n = 1000
    lost = {40, 41, 100, 200, 777}
    stamps = {k: int(k * 10_005_000 + rng.uniform(-2e6, 2e6)) for k in range(n)}
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=n, skip=lost, stamps=stamps)
    (run,) = load_runs(tmp_path / 'bag')
    # slope std of a line fitted through +-2 ms uniform jitter: 1.15 ms / (sqrt(n) std(k)) = 1.3e-7 s
    assert len(run) == n and run.Ts == pytest.approx(0.01 * 1.0005, abs=4 * 1.3e-7)
    assert run.t == pytest.approx(np.arange(n) * run.Ts)
    assert run.x == pytest.approx(0.3 + 0.001 * np.arange(n))      # filled across the drops
    assert run.u == pytest.approx(PWM_LABEL * np.arange(float(n)))


def _slewed_stamps(n, slew_ms, over_s, rng):
    """Stamps of a real-time bridge recording: 10 ms firmware samples mapped onto the host clock
    by an offset that slews by ``slew_ms`` over the first ``over_s`` seconds, +-1 ms jitter."""
    t = np.arange(n) * 0.01
    slew = slew_ms * 1e-3 * np.clip(t / over_s, 0.0, 1.0)
    return {k: int(round((t[k] - slew[k]) * 1e9 + rng.uniform(-1e6, 1e6))) for k in range(n)}


def test_bag_whose_stamps_slew_as_the_bridge_clock_settles_is_accepted(tmp_path):
    """The real-time run of bench/bridge_e2e.py: the bridge's clock offset slewed 3.4 ms in the
    first second (2 ms/s at most), which put stamps more than 25 % of Ts off one straight line and
    the loader refused the bag. The firmware sampled uniformly: one run on the uniform grid."""
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=1000,
              stamps=_slewed_stamps(1000, 3.4, 1.7, np.random.default_rng(2)))
    (run,) = load_runs(tmp_path / 'bag')
    assert len(run) == 1000 and run.Ts == pytest.approx(0.01, rel=1e-3)
    assert run.x == pytest.approx(0.3 + 0.001 * np.arange(1000))
    assert run.u == pytest.approx(PWM_LABEL * np.arange(1000.0))


def test_bag_whose_stamps_wander_more_than_half_a_period_is_an_error(tmp_path):
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=1000,
              stamps=_slewed_stamps(1000, 20.0, 2.0, np.random.default_rng(2)))
    with pytest.raises(DataError, match='the stamps wander'):
        load_runs(tmp_path / 'bag')


def test_bag_with_jitter_is_still_an_error(tmp_path):
    write_bag(tmp_path / 'bag', StoragePlugin.MCAP, n=30, jitter_at=10)
    with pytest.raises(DataError, match='non-uniform time'):
        load_runs(tmp_path / 'bag')


def test_pwm_applied_places_late_commands_where_they_acted(tmp_path):
    """pwm_cmd k is sent in reply to state k, but command 7 reaches the plant a period late:
    the plant's own report (pwm_applied, sent before each step) is what the run keeps."""
    JointState = TS.types['sensor_msgs/msg/JointState']
    Header = TS.types['std_msgs/msg/Header']
    Time = TS.types['builtin_interfaces/msg/Time']
    Float64 = TS.types['std_msgs/msg/Float64']
    t0 = 1_700_000_000_000_000_000
    applied = [float(k) for k in range(20)]
    applied[8], applied[7] = 7.0, 6.0          # over [t7, t8) the plant still ran command 6
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection('/joint_states', JointState.__msgtype__, typestore=TS)
        cc = w.add_connection('/pwm_cmd', Float64.__msgtype__, typestore=TS)
        ca = w.add_connection('/pwm_applied', Float64.__msgtype__, typestore=TS)
        for k in range(20):
            stamp = t0 + k * 10_000_000
            msg = JointState(Header(Time(stamp // 10**9, stamp % 10**9), ''), ['cart', 'pole'],
                             np.array([0.3, 0.0]), np.zeros(2), np.zeros(2))
            w.write(cj, stamp + 100_000, TS.serialize_cdr(msg, JointState.__msgtype__))
            w.write(cc, stamp + 2_000_000, TS.serialize_cdr(Float64(float(k)), Float64.__msgtype__))
            w.write(ca, stamp + 9_000_000, TS.serialize_cdr(Float64(applied[k]), Float64.__msgtype__))
    (run,) = load_runs(tmp_path / 'bag')
    assert run.u == pytest.approx(applied)


def test_a_run_in_si_columns_loads_as_the_same_run_in_percent(tmp_path):
    # another logger's units (s, m, rad, deg), named by the columns' suffixes: the same Run as the
    # thesis format's percent, through a swing past the bottom (unwrapped in every unit)
    k = np.arange(40)
    t_s = 12.5 + 0.01 * k                                     # a clock that does not start at 0
    x_m = 0.3 + 0.2 * np.sin(0.3 * k)
    theta = 2.9 + 0.05 * k                                     # past pi: wraps in every recording
    wrapped = (theta + math.pi) % (2 * math.pi) - math.pi
    u = 10 * np.cos(0.2 * k)
    sp = np.full(40, 0.4)
    pct = write_csv(tmp_path / 'pct.csv', list(zip(1000 * t_s, u, 100 * x_m / RAIL_LENGTH_M, 100 * wrapped / math.pi,
                                                    100 * sp / RAIL_LENGTH_M)), 't_ms,pwm_pct,x_pct,theta_pct,x_setpoint_pct')
    si = write_csv(tmp_path / 'si.csv', list(zip(t_s, u, x_m, wrapped, sp)), 't_s,pwm_pct,x_m,theta_rad,x_setpoint_m')
    deg = write_csv(tmp_path / 'deg.csv', list(zip(1000 * t_s, np.degrees(wrapped), u, x_m)), 't_ms,theta_deg,pwm_pct,x_m')
    (a,), (b,), (c,) = load_runs(pct), load_runs(si), load_runs(deg)
    for r in (a, b, c):
        assert r.t == pytest.approx(0.01 * k, abs=1e-9) and r.Ts == pytest.approx(0.01)
        assert r.x == pytest.approx(x_m, abs=1e-9) and r.u == pytest.approx(u, abs=1e-9)
        assert r.theta == pytest.approx(theta, abs=1e-9) and r.plant == 'cartpole'
    assert a.setpoint == pytest.approx(sp) and b.setpoint == pytest.approx(sp) and c.setpoint is None


@pytest.mark.parametrize('header, words', [
    ('t_s,pwm_pct,x_m', ['missing column', 'the pole angle (theta_pct or theta_rad or theta_deg)']),
    ('t_s,pwm_pct,x_m,x_pct,theta_rad', ['the cart position is given twice (x_pct and x_m)', 'keep one']),
    ('t_s,force_n,x_m,theta_rad', ['missing column', 'the command (pwm_pct)']),
])
def test_si_column_errors_name_what_is_missing_or_doubled(tmp_path, header, words):
    rows = [tuple(0.01 * k if i == 0 else 0.1 for i in range(len(header.split(',')))) for k in range(20)]
    with pytest.raises(DataError) as err:
        load_runs(write_csv(tmp_path / 'bad.csv', rows, header))
    for w in words:
        assert w in str(err.value)
