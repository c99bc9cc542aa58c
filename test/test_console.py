"""The operator console in a real headless browser (Debian's chromium, driven by Playwright),
against real nodes on DDS: plant_sim, the lqr controller and the console.

Pass criteria (written before the run): the page loads and finds plant_sim and lqr; enabling
from the page starts control; a set-point typed in % of the rail moves the cart there (the
page's own plot data ends within 1 cm of it); NaN and out-of-range gains are refused with the
node's reason shown next to the field, and a valid one is applied; a second browser sees the
same live data, is read-only and its requests are refused; the model picked in the page has
its k-step prediction drawn with a fit over 50 % for x (the plant is the model); a cart limit
moved below the cart from the page shows
TRIPPED with the reason and the motor at 0 % on the page (and 0 % on pwm_cmd); Reset then clears
the trip (the page shows the controller disabled, no longer tripped), and after Reset plant and a
set-point inside the new limit, Enable runs control again and Disable stops it: the page shows it
disabled and the motor at 0 % (and 0 % on pwm_cmd). The Diagnose button's round trip: the page asks
the identifier's diagnose job and its report link then opens the ladder's report. Screenshots go to
test-artifacts/console/.
"""
import math
import os
import re
import time

import pytest
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARTIFACTS = os.path.join(ROOT, 'test-artifacts', 'console')
CHROMIUM = '/usr/bin/chromium'
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update', '--disable-sync']


@pytest.fixture
def browser():
    """Debian's chromium through Playwright (never a browser build of Playwright's own)."""
    from playwright.sync_api import sync_playwright
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f'{CHROMIUM} missing: run .ci/install-browser (make test does)')
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def start_console(launch):
    """plant_sim + lqr + console on this test's DDS domain; the console's URL."""
    from ament_index_python.packages import get_package_share_directory
    config = os.path.join(get_package_share_directory('pend_control'), 'config', 'lqr.yaml')
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'watchdog_timeout': 0.5})
    # state_timeout: a loaded 2-core machine stalls the nodes for tens of ms now and then
    launch('pend_control', 'lqr', {'state_timeout': 1.0}, args=['--ros-args', '--params-file', config])
    return launch_console(launch)


def launch_console(launch):
    """The console on this test's DDS domain, on a free port: (its URL, the process)."""
    console = launch('pend_console', 'console', {'port': 0})
    assert console.wait_for_output('console at http://', timeout=60), console.output()
    port = re.search(r'console at http://127\.0\.0\.1:(\d+)/', console.output()).group(1)
    return f'http://127.0.0.1:{port}/', console


LQR_READY = ('window.__pend && window.__pend.status && window.__pend.status.controller === "lqr"'
             ' && window.__pend.buf.t.length > 20 && window.__pend.status.params.length > 0'
             # DDS discovery may find the controller before the plant: wait for both
             ' && window.__pend.status.graph.plant !== null')


def open_page(browser, url, ready=LQR_READY):
    """A new page on ``url``, once the JavaScript condition ``ready`` holds: (page, its errors)."""
    page = browser.new_context(viewport={'width': 1400, 'height': 1050}).new_page()
    errors = []
    page.on('pageerror', lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function(ready, timeout=60000)
    return page, errors


def answered(page, op, act, timeout_ms):
    """Do ``act()`` and return the console's next result of ``op`` (within ``timeout_ms``)."""
    n = page.evaluate(f'window.__pend.results.filter(r => r.op === "{op}").length')
    act()
    page.wait_for_function(f'window.__pend.results.filter(r => r.op === "{op}").length > {n}',
                           timeout=timeout_ms)
    return page.evaluate(f'window.__pend.results.filter(r => r.op === "{op}").pop()')


def last_result(page, op):
    page.wait_for_function(f'window.__pend.results.some(r => r.op === "{op}")', timeout=20000)
    return page.evaluate(f'window.__pend.results.filter(r => r.op === "{op}").pop()')


def test_console_drives_the_loop_refuses_bad_gains_shows_a_trip_and_locks_a_second_browser(
        launch, probe, browser):
    os.makedirs(ARTIFACTS, exist_ok=True)
    url, console = start_console(launch)
    page, errors = open_page(browser, url)
    assert page.text_content('#role') == 'you command'
    assert page.text_content('#plant') == 'plant: plant_sim'
    assert page.is_visible('input[data-param="q_x"]')

    # a second browser: same live data, read-only, its requests refused by the node
    other, other_errors = open_page(browser, url)
    assert 'read-only' in other.text_content('#role')
    assert other.is_visible('#readonly-note') and other.is_disabled('#enable')
    assert other.is_disabled('input[data-param="q_x"]')
    r = other.evaluate('window.__pend.send("enable", {on: true})')
    assert not r['ok'] and 'read-only' in r['message']

    # enable, then a set-point typed in % of the rail: the cart's plot follows. First the lqr must
    # hear the plant (it answers every state, 0 % while disabled): the page seeing the plant's
    # states does not mean the controller's own DDS match is made yet, and an enable before it is
    # rightly refused ('no recent state message'): the likely cause of the two refusals seen in
    # full runs (their message was not printed then; it is now)
    answers = probe.collect(Float64, 'pwm_cmd')
    assert probe.spin_until(lambda: len(answers) > 3, 60), 'the lqr never answered a plant state'
    page.click('#enable')
    enabled = last_result(page, 'enable')
    assert enabled['ok'], (enabled.get('message'), console.output())
    page.wait_for_function('document.querySelector("#safety-state").textContent === "running"', timeout=10000)
    assert page.input_value('#unit') == '%'
    page.fill('#setpoint', '60')
    page.click('#setpoint-go')
    assert last_result(page, 'setpoint')['ok']
    target = 0.6 * 0.866
    follows = f'(p => Math.abs(p.buf.x[p.buf.x.length - 1] - {target}) < 0.01)(window.__pend)'
    page.wait_for_function(follows, timeout=30000)
    other.wait_for_function(follows, timeout=10000)           # the other browser sees it too
    assert page.text_content('#sp-now') == 'now 60.0 %'
    page.fill('#model', 'utfpr2022')                          # the model drawn over the plant
    page.click('#model-set')
    assert last_result(page, 'model')['ok']

    # gains: NaN and out of range refused with the node's reason; a good one applied
    for text, why in (('NaN', 'nan'), ('2e6', '1000000')):
        page.fill('input[data-param="q_x"]', text)
        page.press('input[data-param="q_x"]', 'Enter')
        page.wait_for_function('document.querySelector(\'[data-param-msg="q_x"]\').textContent.startsWith("refused")',
                               timeout=15000)
        msg = page.text_content('[data-param-msg="q_x"]')
        assert 'refused by lqr' in msg and why in msg.lower(), msg
    page.fill('input[data-param="q_x"]', '2')
    page.press('input[data-param="q_x"]', 'Enter')
    page.wait_for_function('document.querySelector(\'[data-param-msg="q_x"]\').textContent === "q_x applied"',
                           timeout=15000)
    page.wait_for_function('window.__pend.status.params.find(p => p.name === "q_x").value === 2',
                           timeout=10000)                     # read back from the node's events
    page.wait_for_function(follows, timeout=20000)            # still balancing at the set-point
    # its k-step prediction arrives with the running fit per signal (compare's method)
    page.wait_for_function('window.__pend.pred && window.__pend.status.overlay.fit_pct', timeout=60000)
    fit = page.evaluate('window.__pend.status.overlay.fit_pct')
    assert fit['x'] > 50 and 'theta' in fit, fit        # the true model (theta: None while at rest)
    assert page.text_content('#fit-x').endswith(' %')
    page.evaluate('window.scrollTo(0, 0)')
    page.screenshot(path=os.path.join(ARTIFACTS, 'console.png'))
    other.screenshot(path=os.path.join(ARTIFACTS, 'console-readonly.png'))

    # a limit moved below the cart from the page (cart_max 0.45 m with the cart at 0.52 m): the
    # supervisor trips at the next state; the page shows why, and the motor at 0 %
    pwm = probe.collect(Float64, 'pwm_cmd')
    page.fill('input[data-param="cart_max"]', '0.45')
    page.press('input[data-param="cart_max"]', 'Enter')
    page.wait_for_function('document.querySelector(\'[data-param-msg="cart_max"]\').textContent === "cart_max applied"',
                           timeout=15000)
    page.wait_for_function('document.querySelector("#safety-state").textContent === "tripped"', timeout=15000)
    reason = page.text_content('#safety-reason')
    assert 'left the operating range' in reason and '0.4500' in reason, reason
    page.wait_for_function('document.querySelector("#u-now").textContent === "0.0 %"', timeout=10000)
    # pwm_cmd as the probe hears it (older commands queued before the trip come first): ten
    # exact zeros in a row
    assert probe.spin_until(lambda: len(pwm) >= 10 and all(m.data == 0.0 for m in pwm[-10:]), timeout=20), \
        [m.data for m in pwm[-10:]]
    assert page.is_visible('#safety-card.tripped')
    page.evaluate('window.scrollTo(0, 0)')
    page.screenshot(path=os.path.join(ARTIFACTS, 'console-tripped.png'))

    # Reset clears the trip (to disabled); Reset plant puts the cart back mid-rail (0.433 m, inside
    # the 0.45 m limit) with the pole upright, a set-point of 50 % keeps it there; Enable runs
    # control again, Disable stops it with the motor at 0 %
    page.click('#reset')
    r = last_result(page, 'reset')
    assert r['ok'], r
    page.wait_for_function('document.querySelector("#safety-state").textContent === "disabled"', timeout=15000)
    assert not page.is_visible('#safety-card.tripped')
    page.click('#plant-reset')
    assert last_result(page, 'plant_reset')['ok']
    page.fill('#setpoint', '50')
    n = page.evaluate('window.__pend.results.filter(r => r.op === "setpoint").length')
    page.click('#setpoint-go')
    page.wait_for_function(f'window.__pend.results.filter(r => r.op === "setpoint").length > {n}', timeout=20000)
    assert last_result(page, 'setpoint')['ok']
    n = page.evaluate('window.__pend.results.filter(r => r.op === "enable").length')
    page.click('#enable')
    page.wait_for_function(f'window.__pend.results.filter(r => r.op === "enable").length > {n}', timeout=20000)
    enabled = last_result(page, 'enable')
    assert enabled['ok'], (enabled.get('message'), console.output())
    page.wait_for_function('document.querySelector("#safety-state").textContent === "running"', timeout=10000)
    page.click('#disable')
    page.wait_for_function(f'window.__pend.results.filter(r => r.op === "enable").length > {n + 1}', timeout=20000)
    disabled = last_result(page, 'enable')
    assert disabled['ok'], disabled
    page.wait_for_function('document.querySelector("#safety-state").textContent === "disabled"', timeout=10000)
    pwm = probe.collect(Float64, 'pwm_cmd')
    page.wait_for_function('document.querySelector("#u-now").textContent === "0.0 %"', timeout=10000)
    assert probe.spin_until(lambda: len(pwm) >= 10 and all(m.data == 0.0 for m in pwm[-10:]), timeout=20), \
        [m.data for m in pwm[-10:]]
    assert not errors and not other_errors, errors + other_errors
    assert math.isfinite(page.evaluate('window.__pend.latency.length'))


def test_console_starts_and_stops_an_identification_experiment_and_names_the_bag(launch, tmp_path):
    """The identification controls through the console's WebSocket (what the page sends), against
    real plant_sim and identifier nodes: start is answered with the bag's path, the status carries
    it, stop ends the experiment and the bag is on disk; a read-only client is refused."""
    import json
    from websockets.sync.client import connect
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0]})
    # a small push and a wide angle limit: the upright pole takes about a second to fall, the
    # stop comes long before
    launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'duration': 30.0, 'amplitude': 1.0,
                                     'limits.theta_max': 1.5, 'sensor_timeout': 1.0})
    url, console = launch_console(launch)
    ws_url = 'ws' + url[len('http'):] + 'ws'

    def request(ws, op, rid, **fields):
        ws.send(json.dumps(dict(op=op, id=rid, **fields)))
        while True:
            m = json.loads(ws.recv(timeout=30))
            if m['type'] == 'result' and m['id'] == rid:
                return m

    def status_until(ws, cond, timeout=60):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = json.loads(ws.recv(timeout=timeout))
            if m.get('status') and cond(m['status']):
                return m['status']
        raise AssertionError('condition not met')

    with connect(ws_url, max_size=None) as ws, connect(ws_url, max_size=None) as viewer:
        json.loads(viewer.recv())
        assert json.loads(ws.recv())['role'] == 'command'
        status_until(ws, lambda s: s['graph']['identifier'] == 'identifier' and s['graph']['plant'] == 'plant_sim')
        assert not request(viewer, 'id_start', 1)['ok']
        deadline, rid = time.monotonic() + 30, 10
        while True:        # until the identifier hears plant_sim (discovery on a loaded machine)
            rid += 1
            r = request(ws, 'id_start', rid)
            if r['ok'] or 'no fresh joint_states' not in r['message'] or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert r['ok'] and r['message'].startswith('recording to ' + str(tmp_path)), r['message']
        bag = r['message'][len('recording to '):]
        r = request(ws, 'id_stop', 3)
        assert r['ok'] and bag in r['message'], r
        st = status_until(ws, lambda s: s['identifier']['bag'] == bag)
        assert st['identifier']['message']
    assert os.path.isdir(bag) and os.listdir(bag), console.output()


def test_console_rig_controls_drive_the_serial_bridge_and_its_firmware(launch, browser, tmp_path):
    """The rig card against the firmware emulator behind a real serial_bridge. Pass criteria
    (written before the run): the page finds serial_bridge as the plant and shows the rig card;
    Reference is confirmed by the firmware; on-board gains with a flipped sign are refused with the
    bridge's reason, valid ones applied and echoed by the firmware; the fan slider sets the
    bridge's fan_pct; Arm, on-board control on and off, and Disarm are each confirmed by the
    firmware; no page errors. Screenshot in test-artifacts/console/console-rig.png."""
    os.makedirs(ARTIFACTS, exist_ok=True)
    link = str(tmp_path / 'due')
    emu = launch('pend_bridge', 'firmware_emulator', args=['--link', link, '--initial-state', '0.433,0,0,0'])
    assert emu.wait_for_output('serving on', 30), emu.output()
    bridge = launch('pend_bridge', 'serial_bridge', {'port': link, 'sensor_timeout': 0.5, 'reply_timeout': 2.0})
    url, _ = launch_console(launch)
    page, errors = open_page(browser, url, 'window.__pend && window.__pend.status && window.__pend.status.graph.plant '
                                           '=== "serial_bridge" && window.__pend.buf.t.length > 20')
    assert page.text_content('#plant') == 'plant: serial_bridge'
    assert page.is_visible('#reference') and page.is_visible('#onboard-gains')

    def result(op, act):
        return answered(page, op, act, 30000)

    r = result('reference', lambda: page.click('#reference'))
    assert r['ok'], (r, bridge.output())
    flipped = '95.7 -445 -1.27 0.01 0.088 0.008 0.078 0.25'     # inner Kp > 0: positive feedback
    page.fill('#onboard-gains', flipped)
    r = result('onboard_gains', lambda: page.click('#onboard-set'))
    assert not r['ok'] and 'flipped sign' in r['message'], r
    page.fill('#onboard-gains', '-100 -445 -1.27 0.01 0.088 0.008 0.078 0.25')
    r = result('onboard_gains', lambda: page.click('#onboard-set'))
    assert r['ok'], r
    page.wait_for_function('window.__pend.status.bridge.gains && window.__pend.status.bridge.gains[0] === -100',
                           timeout=15000)
    r = result('fan', lambda: page.evaluate(
        '(() => { const f = document.getElementById("fan"); f.value = 30; f.dispatchEvent(new Event("change")); })()'))
    assert r['ok'], r
    page.wait_for_function('window.__pend.status.bridge.fan_pct === 30', timeout=15000)
    r = result('arm', lambda: page.click('#arm'))
    assert r['ok'], (r, bridge.output())
    r = result('onboard', lambda: page.click('#onboard-on'))
    assert r['ok'] and 'on-board control on' in r['message'], (r, bridge.output())
    r = result('onboard', lambda: page.click('#onboard-off'))
    assert r['ok'] and 'off' in r['message'], r
    r = result('arm', lambda: page.click('#disarm'))
    assert r['ok'] and 'disabled' in r['message'], r
    page.evaluate('window.scrollTo(0, 0)')
    page.screenshot(path=os.path.join(ARTIFACTS, 'console-rig.png'))
    assert not errors, errors


@pytest.mark.timeout(1200)
def test_console_diagnose_button_runs_the_identifiers_job_and_its_link_opens_the_ladder_report(
        launch, probe, browser, tmp_path):
    """The Diagnose button's round trip, in the browser, against real plant_sim and identifier
    nodes. Pass criteria (written before the run): an experiment started from the page records a
    bag the page names; after it ended, Diagnose is answered at once ('diagnose started': the
    identifier's job, not a call that blocks for minutes); once the identifier names the report on
    /diagnostics, the page shows the report link, and the page it opens is the ladder's report of
    that bag (its 'Ladder from' section, served by the console's /report). The recording is short
    (3 s) and the ladder tiny (one step, one candidate effect), as in test_id_nodes' job test."""
    from diagnostic_msgs.msg import DiagnosticArray
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'watchdog_timeout': 1.0, 'noise_std': [1e-4, 1e-3], 'seed': 3})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'duration': 3.0, 'amplitude': 10.0,
                                           'levels': 8, 'min_hold': 0.1, 'seed': 0,
                                           'diagnose.max_steps': 1, 'diagnose.include': ['cart_viscous'],
                                           'sensor_timeout': 3.0, 'command_timeout': 3.0})
    url, console = launch_console(launch)
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    page, errors = open_page(browser, url, 'window.__pend && window.__pend.status && window.__pend.status.graph.identifier '
                                           '=== "identifier" && window.__pend.status.graph.plant === "plant_sim"')
    assert page.is_hidden('#report')

    def result(op, act):
        return answered(page, op, act, 60000)

    deadline = time.monotonic() + 60
    while True:        # until the identifier hears plant_sim (discovery on a loaded machine)
        r = result('id_start', lambda: page.click('#id-start'))
        if r['ok'] or 'no fresh joint_states' not in r['message'] or time.monotonic() > deadline:
            break
    assert r['ok'] and r['message'].startswith('recording to ' + str(tmp_path)), (r, idn.output())
    bag = r['message'][len('recording to '):]
    page.wait_for_function(f'document.querySelector("#bag").textContent === {bag!r}', timeout=10000)

    def ended():
        return [s for d in diags for s in d.status
                if s.name == 'identifier: experiment' and 'experiment ended' in s.message]
    assert probe.spin_until(ended, 300), idn.output()
    r = result('id_diagnose', lambda: page.click('#id-diagnose'))
    assert r['ok'] and 'diagnose started' in r['message'], (r, idn.output())
    page.wait_for_function('!document.getElementById("report").hidden', timeout=600000)
    report = page.evaluate('window.__pend.status.identifier.report')
    assert report.startswith(os.path.join(bag, 'diagnosis')) and os.path.isfile(report), report
    with page.context.expect_page() as opened:
        page.click('#report')
    shown = opened.value
    shown.wait_for_load_state()
    assert shown.url == f'{url}report', shown.url
    heads = shown.eval_on_selector_all('h2', 'hs => hs.map(h => h.textContent)')
    assert any(h.startswith('Ladder from ') for h in heads), heads
    assert shown.content().count('<h2>') == open(report).read().count('<h2>')
    assert not errors, errors
