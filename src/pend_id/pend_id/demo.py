"""``pend-demo``: the project's main job on the built-in simulator, headless, in five sections.

1. plant      the white-box model: linearisation, and seed 003's plant released near the upright;
2. control    the thesis' ARMAX cascade following 20 -> 35 -> 20 -> 80 % of the rail (simulator core);
3. live       real ROS 2 nodes on DDS: ``plant_sim`` with effects the nominal model lacks, the
              ``lqr`` controller (set-point steps) and the ``identifier`` exciting the closed loop; the recording
              (a rosbag2 bag) is fitted (ARMAX) and diagnosed against the nominal model;
4. thesis     the thesis' identification protocol reproduced on its 28 real runs;
5. real       the diagnosis ladder on the real runs: which effects the real plant needs.

Everything is written into ``--out``: PNG plots, the bag, JSON results and HTML reports.
"""
import argparse
import math
import os
import sys
import time

import numpy as np


def _plot(path, t, series, title):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(series), 1, sharex=True, figsize=(9, 2.2 * len(series)))
    for ax, (label, ys) in zip(np.atleast_1d(axes), series):
        for name, y in ys:
            ax.plot(t[:len(y)], y, label=name)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel('t [s]')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _say(section, text):
    print(f'[{section}] {text}', flush=True)


def plant_section(out, quick):
    from pend_plant.linearize import discrete_model
    from pend_plant.model import load_model
    from pend_plant.simulate import forced_response
    Ad, _, Ts = discrete_model('utfpr2022')
    poles = ', '.join(f'{p.real:.3f}' for p in np.linalg.eigvals(Ad))
    _say('plant', f'utfpr2022 discrete poles at Ts = {Ts} s: {poles} (thesis: 1.059, 0.944, 1, 1)')
    x0 = [0, 0, math.radians(5), 0]
    r = forced_response(load_model('londrina2022:general'), np.zeros(3000), x0)
    r0 = forced_response(load_model('londrina2022:frictionless'), np.zeros(3000), x0)
    _say('plant', f'seed 003 pole released at 5 deg: after 30 s at {math.degrees(r.states[-1, 2]):.1f} deg '
                  f'with friction, still swinging through {math.degrees(np.ptp(r0.states[-300:, 2])):.0f} '
                  'deg without')
    path = _plot(os.path.join(out, 'plant_open_loop.png'), r.t,
                 [('theta [deg]', [('general friction', np.degrees(r.states[:, 2])),
                                   ('frictionless', np.degrees(r0.states[:, 2]))]),
                  ('x [m]', [('general friction', r.states[:, 0]), ('frictionless', r0.states[:, 0])])],
                 'seed 003 plant released near the upright')
    _say('plant', f'plot: {path}')


def control_section(out, quick):
    from pend_control import make_controller
    from pend_plant.limits import OperatingLimits
    from pend_plant.model import load_model
    from pend_plant.simulate import closed_loop
    from pend_plant.units import cart_m_to_pct, cart_pct_to_m
    model = load_model('utfpr2022')
    steps = [20.0, 35.0, 20.0, 80.0]
    hold = 25.0
    sp = np.repeat([float(cart_pct_to_m(s)) for s in steps], int(hold / model.plant.sample_time))
    ctrl = make_controller('cascade_pidf', model, preset='armax_rootlocus')
    r = closed_loop(model, ctrl, len(sp) * model.plant.sample_time,
                    [float(cart_pct_to_m(20.0)), 0, math.radians(2), 0], setpoint=sp,
                    noise=(5e-5, 5e-4), seed=1)
    limits = OperatingLimits.for_rail(model.plant.rail_length)
    inside = all(limits.inside(x, th) for x, _, th, _ in r.states)
    x_pct = cart_m_to_pct(r.states[:, 0])
    ends = [x_pct[int((i + 1) * hold / model.plant.sample_time)] for i in range(len(steps))]
    _say('control', f'ARMAX cascade on utfpr2022, set-points {steps} % of the rail: cart at '
                    f'{", ".join(f"{e:.1f}" for e in ends)} % at the end of each step; '
                    f'{"within" if inside else "OUTSIDE"} the operating limits; '
                    f'peak |PWM| {np.max(np.abs(r.u)):.0f} %')
    path = _plot(os.path.join(out, 'control_setpoints.png'), r.t,
                 [('x [% rail]', [('set-point', cart_m_to_pct(sp)), ('cart', x_pct)]),
                  ('theta [deg]', [('pole', np.degrees(r.states[:, 2]))]),
                  ('u [% PWM]', [('command', r.u)])],
                 'cascade PI-DF (armax_rootlocus preset) on the white-box model')
    _say('control', f'plot: {path}')


def _wait(executor, cond, timeout):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return cond()


def _call(node, executor, srv_type, name, request, timeout):
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=60):
        raise RuntimeError(f'service {name} not available')
    # rmw_fastrtps drops the response to a client whose response reader the server has not matched
    # yet ("failed to send response (timeout)"), though wait_for_service is already true: let the
    # discovery finish on the server's side before the first request
    _wait(executor, lambda: False, 0.1)
    future = client.call_async(request)
    if not _wait(executor, future.done, timeout):
        raise RuntimeError(f'service {name} did not answer in {timeout} s')
    return future.result()


HIDDEN = ['cart_coulomb:b_c=0.8', 'encoder_quantization']

LIVE_PARAMS = {
    # the experiment of pend_id.diagnosis.synthetic, on real nodes: LQR on the nominal model, PRMLS
    # on top of it, the cart set-point stepping between two positions. Every node runs on the
    # plant's simulated time (/clock) and the plant in lockstep: a loaded machine slows the
    # experiment down but cannot change it. (On wall time a stall of the plant longer than the
    # LQR's 0.1 s state_timeout tripped it, and the pole fell: the early ends of the experiment.)
    'plant_sim': {'effects': HIDDEN, 'noise_std': [5e-5, 5e-4], 'seed': 1, 'watchdog_timeout': 5.0,
                  'publish_clock': True},
    'lqr': {'q_x': 200.0, 'q_xdot': 1.0, 'q_theta': 100.0, 'q_thetadot': 1.0, 'r': 0.05 / 0.262 ** 2,
            'discrete': 0.0, 'u_max': 70.0, 'use_sim_time': True},
    'identifier': {'excitation': 'prmls', 'amplitude': 12.0, 'min_hold': 0.08, 'levels': 7, 'seed': 0,
                   'sensor_timeout': 1.0, 'command_timeout': 1.0, 'use_sim_time': True,
                   # the cart set-point steps between two positions every 5 s of the experiment
                   'setpoint.levels': [0.33, 0.53], 'setpoint.period': 5.0},
}


def _table(rows):
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    return '\n'.join('    ' + '  '.join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows)


def live_section(out, quick):
    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import SetBool, Trigger

    from .graph import Running, resolve
    duration = 10.0 if quick else 15.0
    params = {k: dict(v) for k, v in LIVE_PARAMS.items()}
    params['plant_sim']['initial_state'] = [params['identifier']['setpoint.levels'][0], 0.0, 0.0, 0.0]
    params['identifier'].update(bag_folder=out, duration=duration)
    overlay = os.path.join(out, 'demo_params.yaml')
    with open(overlay, 'w') as f:
        yaml.safe_dump({name: {'ros__parameters': p} for name, p in params.items()}, f)
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    argvs = resolve('identification', 'lqr', lockstep=True, params_files=[overlay])
    graph = Running(argvs, out)
    _say('live', f'pend-graph identification --controller lqr --lockstep --params-file {overlay} '
                 f'(plant_sim with hidden effects {", ".join(HIDDEN)}, lqr, identifier); logs in {out}')
    rclpy.init()
    node = rclpy.create_node('pend_demo')
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    states, status, jobs = [], {}, []

    def on_diag(msg):
        for s in msg.status:
            status[s.name] = s
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    node.create_subscription(DiagnosticStatus, '/identifier/job', jobs.append, 50)
    node.create_subscription(JointState, 'joint_states', states.append, 1000)

    def pause(on):
        reply = _call(node, executor, SetParameters, '/plant_sim/set_parameters',
                      SetParameters.Request(parameters=[Parameter('paused', value=on).to_parameter_msg()]), 30)
        if not reply.results[0].successful:
            raise RuntimeError(f'plant_sim refused paused={on}: {reply.results[0].reason}')

    def sim_seconds():
        s = states[-1].header.stamp
        return s.sec + s.nanosec * 1e-9

    def job(what, timeout):
        def mine(j):
            return {v.key: v.value for v in j.values}.get('job') == what

        def over():
            return [j for j in jobs if mine(j) and {v.key: v.value for v in j.values}.get('state') in
                    ('done', 'failed')]
        shown = 0
        end = time.monotonic() + timeout
        while not over() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
            for j in jobs[shown:]:
                if mine(j) and not over():
                    _say('live', f'  {j.message}')
            shown = len(jobs)
        return over()[-1] if over() else None
    try:
        if not _wait(executor, lambda: len(states) > 10, 120):
            raise RuntimeError('no joint_states from plant_sim')
        # The plant's time stands still while the loop is armed and the experiment started, so
        # all of it begins at one simulated instant from the same state and noise seed: in
        # lockstep the run is then the same every time, however the calls are timed.
        pause(True)
        _call(node, executor, Trigger, '/plant_sim/reset', Trigger.Request(), 30)
        _call(node, executor, Trigger, '/lqr/reset', Trigger.Request(), 30)
        _call(node, executor, SetBool, '/lqr/enable', SetBool.Request(data=True), 30)
        reply = _call(node, executor, Trigger, '/identifier/start', Trigger.Request(), 30)
        _say('live', f'plant reset, lqr armed (plant paused); identifier start: {reply.message}')
        n_before = len(states)
        pause(False)
        if not reply.success:
            _say('live', 'no experiment could be started: skipping the fit and the diagnosis')
            return
        _wait(executor, lambda: len(states) > n_before, 60)
        t_start, last = sim_seconds(), -1
        while 'ended' not in getattr(status.get('identifier: experiment'), 'message', ''):
            executor.spin_once(timeout_sec=0.1)
            done = int(sim_seconds() - t_start)
            if done != last and done % 5 == 0:
                _say('live', f'  experiment: {done} of {duration:g} s (simulated)')
                last = done
        _say('live', status['identifier: experiment'].message)
        # The experiment is recorded: the loop is stopped (in lockstep it would run flat out and
        # starve the identifier's fit and diagnosis threads of the interpreter).
        graph.stop(only={'plant_sim', 'lqr'})
        _call(node, executor, Trigger, '/identifier/fit', Trigger.Request(), 30)
        outcome = job('fit', 300)
        _say('live', f'fit: {outcome.message if outcome else "no result"}')
        _say('live', 'diagnose (the ladder on the recording, against the nominal utfpr2022 model) ...')
        _call(node, executor, Trigger, '/identifier/diagnose', Trigger.Request(), 30)
        outcome = job('diagnose', 900)
        diag = status.get('identifier: diagnosis')
        if outcome is None or diag is None:
            _say('live', 'diagnose: no result')
            return
        values = {v.key: v.value for v in diag.values}
        rows = [('step', 'model', 'held-out fit (x, theta)'), ('0', 'utfpr2022', values.get('fit_start', ''))]
        rows += [(k.split()[1], *values[k].split(': held-out fit ')) for k in sorted(values) if k.startswith('step ')]
        _say('live', 'the error falling as the ladder adds effects:\n' + _table(rows))
        _say('live', f'report: {values.get("report")}')
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()


def thesis_section(out, quick):
    from .identification.thesis import report, reproduce
    results = reproduce(_real_data())
    _say('thesis', 'the thesis protocol on its 28 real runs (SPEC section 3):')
    for line in report(results).splitlines():
        print('    ' + line)


def _real_data():
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('pend_id'), 'data', 'tcc_identification')


def real_section(out, quick):
    from .data import load_runs, select
    from .diagnosis import run_ladder
    runs = select(load_runs(_real_data()))
    _say('real', f'ladder from the white-box utfpr2022 model on {len(runs)} real runs ...')
    res = run_ladder(runs, 'utfpr2022', os.path.join(out, 'real_plant'),
                     max_steps=2 if quick else 4,
                     progress=lambda msg: _say('real', f'  {msg}'))
    _say('real', res['summary'])
    _say('real', f'report: {res["report"]}')


SECTIONS = {'plant': plant_section, 'control': control_section, 'live': live_section,
            'thesis': thesis_section, 'real': real_section}


def main(argv=None):
    ap = argparse.ArgumentParser(prog='pend-demo', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default='demo_out', help='folder for plots, bags and reports')
    ap.add_argument('--only', nargs='+', choices=list(SECTIONS), help='run only these sections')
    ap.add_argument('--quick', action='store_true', help='shorter experiment and ladder')
    args = ap.parse_args(argv)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    for name in args.only or SECTIONS:
        t0 = time.perf_counter()
        SECTIONS[name](out, args.quick)
        _say(name, f'done in {time.perf_counter() - t0:.1f} s')
    print(f'everything is in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
