"""The console's ROS-free core: arbitration, request checks, units, samples, safety summary, and
the web server with real WebSocket clients (no ROS)."""
import json
import math
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from pend_console.core import (Arbiter, CommandError, Samples, State, check_request,
                               display_factors, pick_service, position_to_m, safety_summary)
from pend_plant import units


def test_one_browser_commands_the_others_read_only():
    a = Arbiter()
    assert a.join(1) == 'command' and a.join(2) == 'read-only' and a.join(3) == 'read-only'
    ok, why = a.take(2)
    assert not ok and 'browser 1' in why
    a.leave(1)                                  # the commander leaves: the command is free
    assert a.commander is None and not a.may_command(2)
    assert a.take(3)[0] and a.may_command(3) and not a.may_command(2)
    assert a.release(3)[0] and a.commander is None
    assert a.join(4) == 'command'               # the next to come takes the free command


def test_requests_are_checked_read_only_refused_and_numbers_passed_to_the_node():
    with pytest.raises(CommandError, match='read-only'):
        check_request({'op': 'enable', 'on': True}, may_command=False)
    assert check_request({'op': 'take'}, may_command=False) == ('take', {})
    assert check_request({'op': 'enable', 'on': False}, True) == ('enable', {'on': False})
    with pytest.raises(CommandError, match='true or false'):
        check_request({'op': 'enable', 'on': 'yes'}, True)
    with pytest.raises(CommandError, match='unknown request'):
        check_request({'op': 'format_disk'}, True)
    with pytest.raises(CommandError, match='malformed'):
        check_request(['enable'], True)
    with pytest.raises(CommandError, match='missing name'):
        check_request({'op': 'param', 'node': 'lqr', 'value': 1}, True)
    # NaN and out-of-range gains reach the node, which refuses them with its own reason
    op, args = check_request({'op': 'param', 'node': 'lqr', 'name': 'q_x', 'value': 'NaN'}, True)
    assert math.isnan(args['value'])
    assert check_request({'op': 'param', 'node': 'lqr', 'name': 'q_x', 'value': '2e6'}, True)[1]['value'] == 2e6
    with pytest.raises(CommandError, match='not a number'):
        check_request({'op': 'param', 'node': 'lqr', 'name': 'q_x', 'value': 'fast'}, True)
    with pytest.raises(CommandError, match='fan'):
        check_request({'op': 'fan', 'pct': 101}, True)
    with pytest.raises(CommandError, match='8 numbers'):
        check_request({'op': 'onboard_gains', 'gains': [1, 2]}, True)


def test_positions_in_percent_of_the_rail_convert_through_pend_plant_units():
    assert position_to_m('60', '%') == pytest.approx(float(units.cart_pct_to_m(60.0)))
    assert position_to_m(0.5, 'm') == 0.5
    assert display_factors()['%'] * 0.866 == pytest.approx(100.0)
    for bad, unit in [('nan', '%'), ('inf', 'm'), ('x', 'm'), (1.0, 'inch')]:
        with pytest.raises(CommandError):
            position_to_m(bad, unit)
    assert check_request({'op': 'setpoint', 'value': '50', 'unit': '%'}, True)[1]['x'] == pytest.approx(0.433)


def test_services_are_found_under_the_node_name_or_globally():
    before = ['/reset', '/plant_sim/describe_parameters', '/plant_sim/get_parameters']
    after = ['/plant_sim/reset', '/plant_sim/describe_parameters']
    assert pick_service(before, 'reset') == '/reset'
    assert pick_service(after, 'reset') == '/plant_sim/reset'
    assert pick_service(after, 'enable') is None
    assert pick_service(['/lqr/enable', '/lqr/reset'], 'enable') == '/lqr/enable'


def test_samples_keep_the_window_and_pair_each_state_with_the_command_that_led_to_it():
    s = Samples(window_s=1.0)
    for k in range(300):
        s.command(float(k), applied=True, now=k * 0.01)      # pwm_applied before each step
        s.command(-1.0, applied=False, now=k * 0.01)         # pwm_cmd ignored while applied is heard
        s.add(k * 0.01, 0.4 + 1e-4 * k, 0.01, now=k * 0.01)
    assert s.rows[-1][1] - s.rows[0][1] <= 1.0 + 1e-9
    assert [r[4] for r in list(s.rows)[-3:]] == [297.0, 298.0, 299.0]
    got = s.since(s.seq - 2)
    assert got['seq'] == [s.seq - 1, s.seq] and got['u'] == [298.0, 299.0]
    t, u, x, th, t0 = s.run_arrays(0.5)
    assert len(t) == len(u) == len(x) == 50 and t[0] == 0.0 and t0 == pytest.approx(2.49)
    assert u[0] == 250.0          # the command over the step after the first sample
    # a lost sample: only the newest stretch without a gap is used
    s.add(3.05, 0.5, 0.0, now=3.05)
    for k in range(10):
        s.add(3.06 + 0.01 * k, 0.5, 0.0, now=3.1)
    assert s.run_arrays(0.5) is None          # 0.1 s after the gap: too short for 0.5 s
    # without pwm_applied the controller's pwm_cmd counts
    s2 = Samples()
    s2.command(3.0, applied=False, now=0.0)
    s2.add(0.0, 0.4, 0.0, now=0.0)
    assert s2.rows[-1][4] == 3.0
    s2.add(-5.0, 0.4, 0.0, now=0.1)           # time went back: the plot starts over
    assert len(s2.rows) == 1


def test_safety_summary_reports_the_controller_trip_and_other_errors():
    d = {'lqr: lqr': {'level': 2, 'message': 'theta = 0.8 rad outside 0.63 rad', 'values': {'state': 'tripped'}},
         'serial_bridge: link': {'level': 2, 'message': 'port missing', 'values': {}},
         'identifier: experiment': {'level': 0, 'message': 'idle', 'values': {}}}
    s = safety_summary(d, controller='lqr')
    assert s['tripped'] and s['state'] == 'tripped' and 'theta' in s['reason']
    assert s['errors'] == ['serial_bridge: link: port missing']
    assert safety_summary({}, 'lqr')['state'] == 'unknown'


def test_status_is_json_and_identifier_outcome_is_kept():
    st = State()
    st.set_graph('plant_sim', ['smc', 'lqr'], 'identifier')
    assert st.controller == 'lqr'
    st.chosen = 'smc'
    st.set_graph('plant_sim', ['smc', 'lqr'], 'identifier')
    assert st.controller == 'smc'
    st.diagnostic('identifier: diagnosis', b'\x00', 'done', {'bag': '/b/id_1', 'report': '/b/id_1/r.html'})
    st.samples.add(0.0, 0.4, 0.0, 0.0)
    out = json.loads(json.dumps(st.status()))
    assert out['identifier']['bag'] == '/b/id_1' and out['identifier']['report'] == '/b/id_1/r.html'
    assert out['diagnostics'][0]['level'] == 'ok'


def test_live_prediction_is_pend_id_compare_on_the_live_samples():
    from pend_console.prediction import live_prediction
    from pend_control import make_controller
    from pend_id.data import Run
    from pend_id.diagnosis.api import compare
    from pend_plant.model import load_model
    from pend_plant.simulate import closed_loop
    model = load_model('utfpr2022')
    rng = np.random.default_rng(1)
    resp = closed_loop(model, make_controller('lqr', model), 3.0, [0.433, 0, 0.05, 0],
                       setpoint=np.full(300, 0.5))
    x = resp.states[:300, 0] + rng.normal(0, 2e-4, 300)
    th = resp.states[:300, 2] + rng.normal(0, 5e-4, 300)
    t = np.arange(300) * 0.01
    u = np.asarray(resp.u[:300], float)
    out = live_prediction(t, u, x, th, 'utfpr2022', t0=100.0)
    ref = compare([Run('live', t, u, x, th, None, 0.01, 'console')], 'utfpr2022', horizons=())
    assert out['fit_pct'] == pytest.approx(ref['fit_pct'], abs=1e-6)
    assert out['fit_pct']['x'] > 90 and out['fit_pct']['theta'] > 80
    pts = [v for v in out['t'] if v is not None]
    assert pts and 100.0 < min(pts) and max(pts) <= 100.0 + 2.99 + 1e-6
    # the wrong model (half the actuator gain) predicts worse: the overlay shows where it fails
    wrong = model.with_params({'actuator.gain': model.get('actuator.gain') * 0.5})
    bad = live_prediction(t, u, x, th, wrong, weights=out['weights'])
    assert bad['fit_pct']['theta'] < out['fit_pct']['theta'] - 5


# ------------------------------------------------------------------------- the web side
@pytest.fixture
def server():
    from pend_console.web import WebServer
    state = State()
    state.set_graph('plant_sim', ['lqr'], None)
    calls = []

    async def act(client, op, args):
        calls.append((client, op, args))
        return True, f'{op} done'
    web = WebServer(state, act, port=0, rate_hz=50)
    web.start()
    yield web, state, calls
    web.stop()


def test_web_server_serves_the_page_and_arbitrates_browsers(server):
    from websockets.sync.client import connect
    web, state, calls = server
    base = f'http://127.0.0.1:{web.port}'
    page = urllib.request.urlopen(base + '/').read().decode()
    assert '<canvas id="cx">' in page and 'console.js' in page
    assert 'javascript' in urllib.request.urlopen(base + '/console.js').headers['Content-Type']
    for bad in ('/../core.py', '/nothing.js', '/report'):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + bad)
        assert err.value.code == 404
    with connect(f'ws://127.0.0.1:{web.port}/ws') as a, connect(f'ws://127.0.0.1:{web.port}/ws') as b:
        ha, hb = json.loads(a.recv()), json.loads(b.recv())
        assert ha['role'] == 'command' and hb['role'] == 'read-only'
        assert ha['factors']['%'] == pytest.approx(100 / 0.866)
        with state.lock:
            state.samples.add(1.0, 0.43, 0.01, 0.0)
        msg = json.loads(a.recv())
        while msg['type'] != 'data' or not msg['data']['seq']:
            msg = json.loads(a.recv())
        assert msg['data']['x'] == [0.43]
        while 'status' not in msg:                 # the status comes with every 4th update
            msg = json.loads(a.recv())
        assert msg['status']['commander'] == ha['client']
        b.send(json.dumps({'op': 'enable', 'on': True, 'id': 7}))
        r = _result(b, 7)
        assert not r['ok'] and 'read-only' in r['message']
        a.send(json.dumps({'op': 'setpoint', 'value': '50', 'unit': '%', 'id': 8}))
        assert _result(a, 8)['ok']
        a.send('not json')
        assert not _result(a, None)['ok']
        assert calls == [(ha['client'], 'setpoint', {'x': pytest.approx(0.433)})]
    # both left (the server sees the close a moment later): the command is free, and nothing was
    # sent to the graph by leaving
    deadline = time.monotonic() + 10
    while state.arbiter.clients and time.monotonic() < deadline:
        time.sleep(0.01)
    assert state.arbiter.commander is None and not state.arbiter.clients and len(calls) == 1


def _result(ws, rid):
    while True:
        m = json.loads(ws.recv())
        if m['type'] == 'result' and m['id'] == rid:
            return m


def test_the_ladder_report_opens_from_the_page_once_the_identifier_names_it(server, tmp_path):
    """After an experiment and its diagnosis the identifier names the report on /diagnostics; the
    page's link (``/report``) then serves it, and its figures beside it (``/report/NAME``); nothing
    outside the report's folder."""
    web, state, _ = server
    base = f'http://127.0.0.1:{web.port}'
    folder = tmp_path / 'id_1' / 'diagnosis'
    folder.mkdir(parents=True)
    (folder / 'report.html').write_text('<html><img src="report/fit.png"></html>')
    (folder / 'fit.png').write_bytes(b'\x89PNG\r\n\x1a\n')
    (tmp_path / 'id_1' / 'model.json').write_text('{}')
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(base + '/report')
    assert err.value.code == 404 and 'no diagnosis report yet' in err.value.read().decode()
    with state.lock:
        state.set_graph('plant_sim', ['lqr'], 'identifier')
        state.diagnostic('identifier: diagnosis', b'\x00', 'ladder done',
                         {'bag': str(tmp_path / 'id_1'), 'report': str(folder / 'report.html')})
        assert state.status()['identifier']['report'] == str(folder / 'report.html')   # the page's link
    page = urllib.request.urlopen(base + '/report')
    assert page.headers['Content-Type'].startswith('text/html') and b'fit.png' in page.read()
    fig = urllib.request.urlopen(base + '/report/fit.png')
    assert fig.headers['Content-Type'] == 'image/png' and fig.read().startswith(b'\x89PNG')
    for outside in ('/report/model.json', '/report/../model.json', '/report/%2e%2e%2fmodel.json'):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + outside)
        assert err.value.code == 404, outside


def test_go_to_position_is_taken_in_percent_of_the_rail_or_metres():
    """The go-to field (the thesis' goTo, for serial_bridge's cart_goto) in the user's unit, as the
    set-point: % of the rail or m, converted through pend_plant.units (the bridge checks the range
    before it sends the firmware's POSX); a read-only page refused."""
    assert check_request({'op': 'goto', 'value': '50', 'unit': '%'}, True) == ('goto', {'x': pytest.approx(0.433)})
    assert check_request({'op': 'goto', 'value': 0.2, 'unit': 'm'}, True) == ('goto', {'x': pytest.approx(0.2)})
    with pytest.raises(CommandError, match='read-only'):
        check_request({'op': 'goto', 'value': '50', 'unit': '%'}, False)
