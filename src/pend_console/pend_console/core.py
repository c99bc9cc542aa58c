"""The console's state, without ROS: live samples, the graph as seen, who may command, and the
browsers' requests checked and turned into actions.

Everything here is SI (m, rad, s) and % PWM, as on the topics (REP 103). The page may show and
accept cart positions in % of the rail: the one conversion is :mod:`pend_plant.units`; the page
gets the factor from :func:`display_factors` and never converts by a constant of its own.

Threads: the ROS side (:mod:`pend_console.console_node`) adds samples and status from its
executor, the web side (:mod:`pend_console.web`) reads them from its asyncio loop; one lock
guards the shared state.
"""
from collections import deque
import math
import threading

from pend_plant import units

WINDOW_S = 30.0
"""Span of the live plots, s."""


class CommandError(ValueError):
    """A browser request that is refused before reaching the graph (the message says why)."""


# ---------------------------------------------------------------------------------- units
def display_factors(rail_length=units.RAIL_LENGTH_M):
    """Factors the page multiplies SI values by to show them in its units: {'%': % of the rail
    per m, 'm': 1}. Computed by :mod:`pend_plant.units` (the one place of the conversion)."""
    return {'%': float(units.cart_m_to_pct(1.0, rail_length)), 'm': 1.0}


def position_to_m(value, unit, rail_length=units.RAIL_LENGTH_M):
    """A cart position typed in the page (``unit`` '%' of the rail or 'm') in metres.

    Raises CommandError for text that is not a finite number or an unknown unit; the range is
    left to the node that receives it (a controller refuses set-points outside its limits)."""
    x = parse_number(value)
    if not math.isfinite(x):
        raise CommandError(f'position {value!r} is not a finite number')
    if unit == 'm':
        return x
    if unit == '%':
        return float(units.cart_pct_to_m(x, rail_length))
    raise CommandError(f'unknown unit {unit!r}: use % or m')


def parse_number(value):
    """A number from the page: a JSON number or text ('0.5', '1e3', 'NaN', 'inf'). NaN and
    infinities pass (the receiving node refuses them with its own reason); other text raises."""
    if isinstance(value, bool):
        raise CommandError(f'{value!r} is not a number')
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
    raise CommandError(f'{value!r} is not a number')


# ----------------------------------------------------------------------------- arbitration
class Arbiter:
    """One commanding browser, the others read-only.

    The first browser to connect commands; when it leaves, or releases, the command is free
    and the next browser to ask (or to connect) takes it. A browser leaving stops nothing in
    the graph: the controllers' and the bridge's own watchdogs keep the motor safe."""

    def __init__(self):
        self.clients = []
        self.commander = None

    def join(self, client):
        self.clients.append(client)
        if self.commander is None:
            self.commander = client
        return self.role(client)

    def leave(self, client):
        if client in self.clients:
            self.clients.remove(client)
        if self.commander == client:
            self.commander = None

    def take(self, client):
        """(ok, message): the command, if nobody else has it."""
        if self.commander in (None, client):
            self.commander = client
            return True, 'you command the plant'
        return False, f'read-only: browser {self.commander} commands; it must release first'

    def release(self, client):
        if self.commander == client:
            self.commander = None
            return True, 'command released: this page is read-only'
        return False, 'this page does not command'

    def role(self, client):
        return 'command' if self.commander == client else 'read-only'

    def may_command(self, client):
        return self.commander == client


# --------------------------------------------------------------------------- requests
OPS = {
    # op: (needs the command, required fields)
    'take': (False, ()), 'release': (False, ()),
    'select_controller': (True, ('node',)),
    'enable': (True, ('on',)), 'reset': (True, ()),
    'setpoint': (True, ('value', 'unit')), 'goto': (True, ('value', 'unit')),
    'param': (True, ('node', 'name', 'value')),
    'plant_reset': (True, ()), 'reference': (True, ()), 'arm': (True, ('on',)),
    'onboard': (True, ('on',)), 'onboard_gains': (True, ('gains',)), 'fan': (True, ('pct',)),
    'id_start': (True, ()), 'id_stop': (True, ()), 'id_diagnose': (True, ()),
    'model': (True, ('name',)),
}


def check_request(msg, may_command):
    """The request ``msg`` (a dict from the page) checked: returns (op, args) or raises
    CommandError. Read-only browsers may only ask for the command."""
    if not isinstance(msg, dict) or not isinstance(msg.get('op'), str):
        raise CommandError('malformed request: expected {"op": ..., ...}')
    op = msg['op']
    if op not in OPS:
        raise CommandError(f'unknown request {op!r}')
    needs_command, fields = OPS[op]
    if needs_command and not may_command:
        raise CommandError('read-only: another browser commands the plant')
    missing = [f for f in fields if f not in msg]
    if missing:
        raise CommandError(f'{op}: missing {", ".join(missing)}')
    args = {f: msg[f] for f in fields}
    if op in ('enable', 'arm', 'onboard') and not isinstance(args['on'], bool):
        raise CommandError(f'{op}: "on" must be true or false')
    if op in ('setpoint', 'goto'):
        args = {'x': position_to_m(args['value'], args['unit'])}
    elif op == 'param':
        args['value'] = parse_number(args['value'])
    elif op == 'fan':
        pct = parse_number(args['pct'])
        if not (math.isfinite(pct) and pct == int(pct) and 0 <= pct <= 100):
            raise CommandError(f'fan {args["pct"]!r}: an integer 0-100 % PWM')
        args = {'pct': int(pct)}
    elif op == 'onboard_gains':
        g = args['gains']
        if not isinstance(g, list) or len(g) != 8:
            raise CommandError('on-board gains: 8 numbers (inner Kp Ki Kd Tf, outer Kp Ki Kd Tf)')
        args = {'gains': [parse_number(v) for v in g]}
    elif op == 'model':
        if not isinstance(args['name'], str):
            raise CommandError('model: a shipped name or a YAML path, or "" for none')
        args = {'name': args['name'].strip()}
    return op, args


def pick_service(services, leaf):
    """The name of the service ending in ``/leaf`` among ``services`` (names a node offers,
    from ``get_service_names_and_types_by_node``), or None. Works whether the node offers it
    under its own name (``/plant_sim/reset``) or globally (``/reset``)."""
    names = [n for n in services if n.rstrip('/').split('/')[-1] == leaf]
    # several (e.g. remapped twice): the shortest, i.e. the least nested one
    return min(names, key=len) if names else None


# ----------------------------------------------------------------------------- samples
class Samples:
    """The last ``window_s`` seconds of the plant: one row per joint_states message.

    Each row: seq (running number), t (header stamp, s), x (m), theta (rad), u (% PWM: the last
    command heard when the state arrived, i.e. the one in force over the step that led to it:
    plant_sim and the bridge publish ``pwm_applied`` before each step, the controllers
    ``pwm_cmd`` right after each state), and the receive time."""

    def __init__(self, window_s=WINDOW_S):
        self.window_s = float(window_s)
        self.rows = deque()
        self.seq = 0
        self.u = 0.0
        self._applied_at = None

    def command(self, u, applied, now):
        """A command heard: ``applied`` (pwm_applied, what the plant really got) is preferred;
        pwm_cmd counts only when no pwm_applied was heard for 0.5 s."""
        if not math.isfinite(u):
            return
        if applied:
            self._applied_at = now
        elif self._applied_at is not None and now - self._applied_at < 0.5:
            return
        self.u = float(u)

    def add(self, t, x, theta, now):
        if self.rows and t < self.rows[-1][1]:     # time went back (a replay, a new plant): start over
            self.rows.clear()
        self.seq += 1
        self.rows.append((self.seq, float(t), float(x), float(theta), self.u, now))
        while self.rows[-1][1] - self.rows[0][1] > self.window_s:
            self.rows.popleft()

    def since(self, seq):
        """Columns of the rows after ``seq``: {'seq', 't', 'x', 'th', 'u'} (lists)."""
        rows = []
        for r in reversed(self.rows):          # newest first, stop at the first one already sent
            if r[0] <= seq:
                break
            rows.append(r)
        rows.reverse()
        return {'seq': [r[0] for r in rows], 't': [r[1] for r in rows], 'x': [r[2] for r in rows],
                'th': [r[3] for r in rows], 'u': [r[4] for r in rows]}

    def run_arrays(self, span_s):
        """The last ``span_s`` s as the arrays of a recording for the model's prediction:
        (t, u, x, theta, t of the first sample), t from 0 on the plant's sample grid, u[k] the
        command over step k -> k+1; only the newest stretch without a lost sample (a gap over
        1.5 sample periods, the period being the median spacing). None if shorter than span_s / 2."""
        rows = list(self.rows)
        if len(rows) < 3:
            return None
        tail = rows[-200:]
        gaps = sorted(b[1] - a[1] for a, b in zip(tail, tail[1:]))
        Ts = gaps[len(gaps) // 2]
        start = len(rows) - 1
        t_end = rows[-1][1]
        while start > 0 and t_end - rows[start - 1][1] <= span_s + 1e-9 and \
                rows[start][1] - rows[start - 1][1] < 1.5 * Ts:
            start -= 1
        seg = rows[start:]
        if seg[-1][1] - seg[0][1] < 0.5 * span_s:
            return None
        t = [r[1] - seg[0][1] for r in seg[:-1]]
        u = [r[4] for r in seg[1:]]             # the command that acted after each sample
        x = [r[2] for r in seg[:-1]]
        th = [r[3] for r in seg[:-1]]
        return t, u, x, th, seg[0][1]


# ----------------------------------------------------------------------------- diagnostics
LEVELS = {0: 'ok', 1: 'warn', 2: 'error', 3: 'stale'}


def safety_summary(statuses, controller=None, plant=None):
    """What the page shows as the safety state, from the latest /diagnostics statuses
    ({name: {'level', 'message', 'values'}}): the running controller's supervisor state and
    reason, and any ERROR from another node (the bridge's trips, the identifier's refusals)."""
    out = {'state': 'unknown', 'tripped': False, 'reason': 'no diagnostics from a controller yet',
           'errors': []}
    for name, st in statuses.items():
        node = name.split(':')[0].strip()
        if controller and node == controller:
            vals = st.get('values', {})
            out['state'] = vals.get('state', LEVELS.get(st['level'], '?'))
            out['tripped'] = out['state'] == 'tripped' or st['level'] >= 2
            out['reason'] = st['message']
        elif st['level'] >= 2:
            out['errors'].append(f'{name}: {st["message"]}')
        if plant and node == plant and st['level'] >= 2:
            out['tripped'] = True
    return out


class State:
    """Everything the page shows, behind one lock: samples, set-point, graph, diagnostics,
    parameters of the selected controller, identifier's outcome, model overlay."""

    def __init__(self, window_s=WINDOW_S):
        self.lock = threading.Lock()
        self.samples = Samples(window_s)
        self.arbiter = Arbiter()
        self.setpoint = None
        self.diagnostics = {}
        self.graph = {'plant': None, 'controllers': [], 'identifier': None}
        self.controller = None            # the selected controller's node name
        self.chosen = None                # chosen in the page (else the only/first running one)
        self.params = {}                  # node -> {name: {value, lo, hi, description, type}}
        self.identifier = {'bag': None, 'report': None, 'message': ''}
        self.overlay = {'model': '', 'fit_pct': None, 'message': 'no model selected'}
        self.events = deque(maxlen=20)    # (time, text): results of the commands, for every page

    def set_graph(self, plant, controllers, identifier):
        self.graph = {'plant': plant, 'controllers': sorted(controllers), 'identifier': identifier}
        if self.chosen in controllers:
            self.controller = self.chosen
        else:
            self.controller = sorted(controllers)[0] if controllers else None

    def diagnostic(self, name, level, message, values):
        level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)  # a byte in rclpy
        self.diagnostics[name] = {'level': level, 'message': message, 'values': dict(values)}
        node = name.split(':')[0].strip()
        if node == self.graph.get('identifier'):
            self.identifier['message'] = message
            for key in ('bag', 'last_bag'):
                if values.get(key):
                    self.identifier['bag'] = values[key]
            if values.get('report'):
                self.identifier['report'] = values['report']

    def status(self):
        """The JSON-ready status every page gets with each update."""
        sup = safety_summary(self.diagnostics, self.controller, self.graph['plant'])
        params = self.params.get(self.controller, {})
        plant = self.graph['plant']
        bridge = self.params.get(plant, {}) if plant == 'serial_bridge' else {}
        return {'graph': self.graph, 'controller': self.controller, 'safety': sup,
                'params': [dict(name=n, **p) for n, p in sorted(params.items())],
                'bridge': {n: bridge[n]['value'] for n in ('fan_pct', 'gains') if n in bridge},
                'setpoint': self.setpoint, 'identifier': dict(self.identifier),
                'overlay': dict(self.overlay), 'commander': self.arbiter.commander,
                'clients': len(self.arbiter.clients),
                'diagnostics': [{'name': n, 'level': LEVELS.get(d['level'], '?'), 'message': d['message']}
                                for n, d in sorted(self.diagnostics.items())],
                'events': list(self.events)}


__all__ = ['Arbiter', 'CommandError', 'Samples', 'State', 'WINDOW_S', 'check_request',
           'display_factors', 'parse_number', 'pick_service', 'position_to_m', 'safety_summary']
