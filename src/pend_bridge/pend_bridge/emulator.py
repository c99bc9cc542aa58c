"""A firmware emulator: the Arduino Due of the plant on the far side of a pseudo-terminal.

:class:`FirmwareEmulator` opens a pty pair and serves protocol version 2 on the slave side, the
way the real firmware serves its USB serial port: every Ts (the model's sample time, 10 ms) it runs
the thesis' main loop (SPEC section 4): getSerialData() -> updateInfo() -> checkLimits() ->
controlPlant() or goTo() or the host PWM -> INFO frame, advancing a
:class:`pend_plant.simulate.PlantSimulator`. Anything that opens :attr:`FirmwareEmulator.port`
(pyserial, ``serial_bridge``, a terminal program) talks to it as to the real board.

Firmware behaviour emulated:

* Encoders count from power-up: until ``<SETX>`` / ``<SET0>`` the reported cart position and pole
  angle are relative to where they were at boot (``isREFX`` / ``isREFT1`` clear). Referencing
  removes the offsets, instantly (the real board's homing takes time).
* ``isAble`` = both encoders referenced and the plant inside the operating limits (cart 5-95 %
  of the rail, |theta| <= 36 deg, :class:`pend_plant.limits.OperatingLimits`). The motor is
  driven only while ``isAble`` (``goTo()`` needs only the cart reference and range). Leaving the
  limits while the motor is driven stops it, switches on-board control off and latches
  ``LIMIT_TRIP``: the motor stays off until ``<RESET>`` (``<START>`` does not clear it).
* Host heartbeat (v2): no valid host frame for :data:`~pend_bridge.protocol.HEARTBEAT_TIMEOUT`
  s while connected stops every motion (host PWM, on-board control, ``POSX``), disconnects and
  latches ``HOST_LOST`` until ``<RESET>``.
* ``protocol=1`` emulates a firmware of protocol version 1 (no CRC, no heartbeat), for testing
  that a v2 host refuses it.
* The motor moves only while ``isConnected`` (``<START>``, cleared by ``<STOP>``). Host PWM
  (``<PWM#pct>``) applies while fresh: no PWM frame for ``pwm_timeout`` s (0.1 s) zeroes it.
  ``<CTRL#1>`` runs the on-board cascade PI-DF (:class:`pend_control.cascade.CascadePIDF`, gains
  from ``<GAIN#...>``, set-point from ``<SPX#...>``, output limit 70 %); ``<POSX#pct>`` moves the
  cart there with a PD law (isManual) while control is off.
* Fault injection for tests: :meth:`inject` raw bytes, :meth:`drop_info`, :meth:`truncate_info`,
  :meth:`mute` (no output for a while), :meth:`unplug` / :meth:`replug` (the USB cable), random
  garbage / drops at given rates, send ``jitter`` (s) and a firmware clock ``drift`` (ppm).
* ``lockstep`` (tests only; a real plant does not wait): after each INFO, while the host drives the
  motor, the next cycle waits (up to ``lockstep`` s of wall time) for the host's PWM frame that
  answers it, and, when the host heartbeat is about to time out, for any host frame. A host
  process that stalls on a loaded machine then pauses the plant instead of letting it run without
  control; the cycle then catches up with the wall-clock schedule (no resynchronisation), so the
  firmware's time stamps keep to the host's clock and a recording through the bridge stays one
  uniform run. The physics no longer depends on how the host was scheduled.
"""
import argparse
from collections import deque
import math
import os
import pty
import signal
import sys
import threading
import time
import tty

import numpy as np

from pend_plant import units
from pend_plant.effect_spec import parse_effect
from pend_plant.limits import OperatingLimits
from pend_plant.model import load_model
from pend_plant.simulate import PlantSimulator, upright

from .kinematics import angle_to_unit_range
from .protocol import (HEARTBEAT_TIMEOUT, PROTOCOL_VERSION, SEQ_MODULUS, Flags, FrameParser,
                       Info, encode)

DEFAULT_GAINS = (-95.7, -445.0, -1.27, 0.010, 0.088, 0.008, 0.078, 0.250)
"""Boot gains: the thesis' ARMAX root-locus tuning (Table 14), inner then outer Kp, Ki, Kd, Tf."""

CONTROL_LIMIT_PCT = 70.0
"""Output clamp of the on-board controller (thesis Fig. 38), % PWM."""

GOTO_KP = 0.5             # % PWM per % of rail, goTo() PD law
GOTO_KD = 0.2             # % PWM per (% of rail)/s
GOTO_LIMIT_PCT = 25.0     # % PWM
GOTO_TOLERANCE_PCT = 0.5  # % of rail (and 0.5 %/s) to call the move done


LOCKSTEP_CATCHUP = 2.0
"""In lockstep, a cycle further than this behind the wall-clock schedule (s) resynchronises
instead of catching up (a host that is really gone, not one that stalled)."""


class FirmwareEmulator:
    """The firmware and plant behind a pty; :attr:`port` is the device path to open.

    model: model name/path or Model; x0: initial true state (x m, xdot, theta rad, thetadot),
    default mid-rail and upright; noise: (x m, theta rad) sensor noise std; pwm_timeout: firmware
    PWM watchdog, s; garbage_rate / drop_rate: probability per INFO frame of sending a burst of
    garbage / of not sending it; link: optional symlink path to the pty; jitter: each INFO leaves
    up to this many s late (uniform; the firmware's time stamps stay on the Ts grid); drift: the
    firmware clock runs this many ppm fast (t_ms = t (1 + drift 1e-6)); protocol: 2, or 1 to
    emulate an old firmware; lockstep: see the module docstring (0: off, the real-time default).
    """

    def __init__(self, model='utfpr2022', x0=None, *, noise=None, seed=None, pwm_timeout=0.1,
                 garbage_rate=0.0, drop_rate=0.0, link=None, jitter=0.0, drift=0.0, protocol=2,
                 lockstep=0.0):
        self.model = load_model(model)
        rail = self.model.plant.rail_length
        self.rail_length = rail if rail > 0 else units.RAIL_LENGTH_M
        x0 = upright(self.model) if x0 is None else np.asarray(x0, dtype=float)
        self.sim = PlantSimulator(self.model, x0, noise=noise, seed=seed)
        self.sim.step(0.0)        # compile the simulation kernel before serving (numba)
        self.sim.reset(x0)
        self.Ts = self.sim.Ts
        self.limits = OperatingLimits.for_rail(self.rail_length)
        self.pwm_timeout = float(pwm_timeout)
        self.garbage_rate, self.drop_rate = float(garbage_rate), float(drop_rate)
        self.jitter, self.drift = float(jitter), float(drift)
        self.protocol = int(protocol)
        self.lockstep = float(lockstep)
        self._early = []                      # host frames read while waiting in lockstep
        self._info_sent = False
        self._rng = np.random.default_rng(seed)
        self.link = link
        self._lock = threading.Lock()
        self._master = self._slave = None
        self.replug()
        self._parser = FrameParser(self.protocol)
        self._thread = None
        self._running = False
        self._received = deque(maxlen=20000)  # (firmware time s, Frame) of every command
        self._history = deque(maxlen=20000)   # (seq, reading (4,) SI, pwm applied %)
        self._boot = self.sim.last_measurement.copy()
        self.seq = 0
        self.connected = self.control_on = self.manual = False
        self.ref_x = self.ref_theta = False
        self.trip = False
        self.host_lost = False
        self._host_t = -math.inf          # firmware time of the last valid host frame
        self.able = False
        self.setpoint_pct = 50.0
        self.goto_pct = None
        self.fan_pct = 0
        self.gains = tuple(DEFAULT_GAINS)
        self._controller = None
        self.host_pwm = 0.0
        self._host_pwm_t = -math.inf
        self.pwm = 0.0
        self.sent_bytes = 0
        self.sent_times = deque(maxlen=200000)  # (seq, perf_counter s) of every INFO written
        self.timestamps = None                # see start(timestamps=True)
        self._rx = deque()
        self._pending = bytearray()
        self._drop = self._truncate = 0
        self._mute_until = -math.inf

    # --- fault injection (thread-safe) -----------------------------------------------------
    def inject(self, data):
        """Send raw bytes before the next INFO frame."""
        with self._lock:
            self._pending += bytes(data)

    def drop_info(self, n):
        """Skip the next ``n`` INFO frames (their seq numbers are used up)."""
        with self._lock:
            self._drop += int(n)

    def truncate_info(self, n):
        """Send the next ``n`` INFO frames cut in the middle (no closing ``>``)."""
        with self._lock:
            self._truncate += int(n)

    def unplug(self):
        """Pull the USB cable: the pty disappears (the host's reads fail); the firmware runs on."""
        with self._lock:
            fds, self._master, self._slave = (self._master, self._slave), None, None
        for fd in fds:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)

    def replug(self):
        """Plug the cable back in: a new pty (a new device path), ``link`` points at it."""
        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.port = os.ttyname(slave)
        if self.link:
            if os.path.islink(self.link):
                os.unlink(self.link)
            os.symlink(self.port, self.link)
        with self._lock:
            self._master, self._slave = master, slave
        return self.port

    def mute(self, seconds):
        """Send nothing for ``seconds`` of firmware time; commands are still read and obeyed."""
        with self._lock:
            self._mute_until = self.sim.t + float(seconds)

    @property
    def received(self):
        """(firmware time s, Frame) of every command received, oldest first (a copy)."""
        return list(self._received)       # list(deque) runs in C: safe against the firmware thread

    @property
    def history(self):
        """(seq, reading (x m, xdot, theta rad, thetadot) as reported, PWM %) per INFO (a copy)."""
        return list(self._history)

    @property
    def muted(self):
        return self.sim.t < self._mute_until

    # --- the firmware -------------------------------------------------------------------------
    @property
    def flags(self):
        f = Flags(0)
        for bit, on in ((Flags.CONNECTED, self.connected), (Flags.CONTROL_ON, self.control_on),
                        (Flags.ABLE, self.able), (Flags.MANUAL, self.manual),
                        (Flags.REF_X, self.ref_x), (Flags.REF_THETA, self.ref_theta),
                        (Flags.PWM_FRESH, self._pwm_fresh()), (Flags.LIMIT_TRIP, self.trip),
                        (Flags.HOST_LOST, self.host_lost)):
            if on:
                f |= bit
        return f

    def _pwm_fresh(self):
        return self.sim.t - self._host_pwm_t <= self.pwm_timeout + 1e-9

    def _write(self, data):
        if self._master is None:              # unplugged
            return
        try:
            n = os.write(self._master, data)
        except (BlockingIOError, OSError, TypeError):  # nobody reads: lost, as on USB CDC
            return
        self.sent_bytes += n

    def _reply(self, *frame):
        if not self.muted:
            self._write(encode(*frame, version=self.protocol))

    def _read_commands(self):
        """getSerialData(): every complete frame received since the last cycle."""
        frames, self._early = self._early, []
        if self.timestamps is not None:            # the receiver thread has read them already
            while self._rx:
                frames.append(self._rx.popleft())
        while self.timestamps is None and self._master is not None:
            try:
                chunk = os.read(self._master, 4096)
            except (BlockingIOError, OSError, TypeError):
                break
            if not chunk:
                break
            frames += self._parser.feed(chunk)
        for frame in frames:
            self._received.append((self.sim.t, frame))
            self._host_t = self.sim.t
            self._obey(frame)
        if (self.protocol >= 2 and self.connected
                and self.sim.t - self._host_t > HEARTBEAT_TIMEOUT + 1e-9):
            # the host is gone (crashed, killed, cable pulled): nothing may keep moving
            self.connected = self.control_on = self.manual = False
            self.host_pwm, self._host_pwm_t = 0.0, -math.inf
            self.host_lost = True

    def _obey(self, frame):
        cmd, v = frame.command, frame.values
        if cmd == 'START':
            self.connected = True
            if self.protocol < 2:
                self.trip = False              # version 1 cleared the trip on START
            self._reply('VER', self.protocol)
            self._reply('GAIN', *self.gains)
        elif cmd == 'STOP':
            self.connected = self.control_on = self.manual = False
            self.host_pwm, self._host_pwm_t = 0.0, -math.inf
        elif cmd == 'VER':
            self._reply('VER', self.protocol)
        elif cmd == 'RESET':
            self.trip = self.host_lost = False
        elif cmd == 'HB':
            pass                               # its arrival is all that counts
        elif cmd == 'SETX':
            self.ref_x = True
        elif cmd == 'SET0':
            self.ref_theta = True
        elif cmd == 'SPX':
            self.setpoint_pct = v[0]
        elif cmd == 'POSX':
            if self.connected and self.ref_x and not self.control_on:
                self.goto_pct, self.manual = v[0], True
        elif cmd == 'FAN_SPD':
            self.fan_pct = int(v[0])
        elif cmd == 'PWM':
            self.host_pwm, self._host_pwm_t = v[0], self.sim.t
        elif cmd == 'CTRL':
            if v[0] and self.connected and self.able:
                self.control_on, self.manual = True, False
                self._controller = self._build_controller()
            elif not v[0]:
                self.control_on = False
        elif cmd == 'GAIN':
            self.gains = tuple(v)
            if self._controller is not None:
                self._controller = self._build_controller()
            self._reply('GAIN', *self.gains)

    def _build_controller(self):
        from pend_control.cascade import CascadePIDF
        g = self.gains
        inner = dict(zip(('Kp', 'Ki', 'Kd', 'Tf'), g[:4]))
        outer = dict(zip(('Kp', 'Ki', 'Kd', 'Tf'), g[4:]))
        return CascadePIDF(inner, outer, Ts=self.Ts, u_max=CONTROL_LIMIT_PCT,
                           rail_length=self.rail_length)

    def reading(self):
        """updateInfo(): (x m, xdot, theta rad, thetadot) as the encoders report them now."""
        y = self.sim.last_measurement.copy()
        if not self.ref_x:
            y[0] -= self._boot[0]
        if not self.ref_theta:
            y[2] -= self._boot[2]
        y[2] = angle_to_unit_range(y[2])
        return y

    def _motor(self, y):
        """checkLimits() then controlPlant() / goTo() / host PWM: the PWM for the next Ts, %."""
        x_pct = float(units.cart_m_to_pct(y[0], self.rail_length))
        cart_ok = self.ref_x and self.limits.cart_min <= y[0] <= self.limits.cart_max
        was_able = self.able
        self.able = cart_ok and self.ref_theta and abs(y[2]) <= self.limits.theta_max
        fresh = self._pwm_fresh()
        driving = self.control_on or self.manual or (fresh and self.host_pwm != 0.0)
        if not self.connected or self.trip or self.host_lost:
            return 0.0
        if self.manual:
            if not cart_ok:
                self.manual, self.trip = False, True
                return 0.0
            err = self.goto_pct - x_pct
            v_pct = float(units.cart_m_to_pct(y[1], self.rail_length))
            if abs(err) < GOTO_TOLERANCE_PCT and abs(v_pct) < GOTO_TOLERANCE_PCT:
                self.manual = False
                return 0.0
            return float(np.clip(GOTO_KP * err - GOTO_KD * v_pct, -GOTO_LIMIT_PCT, GOTO_LIMIT_PCT))
        if not self.able:
            if driving and was_able:      # left the limits under power: stop and latch
                self.control_on, self.trip = False, True
            return 0.0
        if self.control_on:
            sp = float(units.cart_pct_to_m(self.setpoint_pct, self.rail_length))
            return float(self._controller.step(y, sp))
        return float(np.clip(self.host_pwm, -100.0, 100.0)) if fresh else 0.0

    def _send_info(self, y):
        t_ms = int(round(self.sim.t * (1.0 + self.drift * 1e-6) * 1000)) % SEQ_MODULUS
        info = Info(self.seq, t_ms,
                    float(units.cart_m_to_pct(y[0], self.rail_length)),
                    float(units.angle_rad_to_pct(y[2])), self.pwm, self.setpoint_pct, self.flags)
        self._history.append((self.seq, y.copy(), self.pwm))
        self.seq = (self.seq + 1) % SEQ_MODULUS
        with self._lock:
            pending, self._pending = bytes(self._pending), bytearray()
            drop = self._drop > 0 or self._rng.random() < self.drop_rate
            truncate = self._truncate > 0
            self._drop = max(0, self._drop - 1)
            if not drop:
                self._truncate = max(0, self._truncate - 1)
        self._info_sent = False
        if self.muted:
            return
        if self.garbage_rate and self._rng.random() < self.garbage_rate:
            pending += bytes(self._rng.integers(0, 256, int(self._rng.integers(1, 40)),
                                                dtype=np.uint8))
        if pending:
            self._write(pending)
        if drop:
            return
        data = info.encode(self.protocol)
        self._write(data[:len(data) // 2] if truncate else data + b'\r\n')
        self._info_sent = not truncate
        self.sent_times.append((info.seq, time.perf_counter()))

    def step(self):
        """One firmware cycle (Ts): read commands, sense, decide the PWM, report, advance."""
        self._read_commands()
        y = self.reading()
        self.pwm = self._motor(y)
        self._send_info(y)
        self.sim.step(self.pwm)

    # --- running in real time ---------------------------------------------------------------
    def start(self, timestamps=False):
        """Run :meth:`step` every Ts of wall time in a background thread.

        ``timestamps``: a second thread reads the port as bytes arrive and keeps
        (perf_counter s, Frame) of every host frame in :attr:`timestamps` (for latency
        benchmarks; the firmware cycle itself still obeys them once per Ts)."""
        if timestamps and self.lockstep:
            raise ValueError('timestamps (a latency benchmark) and lockstep exclude each other')
        if timestamps:
            self.timestamps = deque(maxlen=200000)
            self._rx_thread = threading.Thread(target=self._receive, name='firmware-rx',
                                               daemon=True)
        self._running = True
        self._thread = threading.Thread(target=self._run, name='firmware', daemon=True)
        self._thread.start()
        if timestamps:
            self._rx_thread.start()
        return self

    def _receive(self):
        import select
        while self._running:
            fd = self._master
            if fd is None:
                time.sleep(0.01)
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.05)
                chunk = os.read(fd, 4096) if ready else b''
            except (BlockingIOError, OSError, ValueError, TypeError):
                continue
            now = time.perf_counter()
            for frame in self._parser.feed(chunk):
                self.timestamps.append((now, frame))
                self._rx.append(frame)

    def _await_host(self):
        """Lockstep: wait for the host's answer to the INFO just sent (see the module docstring)."""
        driving = self._info_sent and self.connected and self._pwm_fresh() and self.host_pwm != 0.0
        beat = (self.protocol >= 2 and self.connected
                and self.sim.t - self._host_t >= HEARTBEAT_TIMEOUT - 2 * self.Ts)
        if not (driving or beat):
            return
        import select
        deadline = time.monotonic() + self.lockstep
        while self._running:
            left = deadline - time.monotonic()
            fd = self._master
            if left <= 0 or fd is None:
                return
            try:
                ready, _, _ = select.select([fd], [], [], min(left, 0.05))
                chunk = os.read(fd, 4096) if ready else b''
            except (BlockingIOError, OSError, ValueError, TypeError):
                continue
            frames = self._parser.feed(chunk)
            self._early += frames
            if any(f.command == 'PWM' for f in frames) if driving else frames:
                return

    def _run(self):
        next_t = time.monotonic()
        behind = LOCKSTEP_CATCHUP if self.lockstep else 5 * self.Ts
        while self._running:
            self.step()
            if self.lockstep:
                self._await_host()
            next_t += self.Ts
            # the next INFO leaves up to `jitter` late; the schedule itself does not drift
            late = self._rng.uniform(0.0, self.jitter) if self.jitter else 0.0
            delay = next_t + late - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -behind:             # fell behind (a loaded machine): resynchronise
                next_t = time.monotonic()

    def stop(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def close(self):
        self.stop()
        self.unplug()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def last_pwm_command(self):
        """(firmware time s, %) of the last PWM frame received, or None."""
        for t, frame in reversed(self.received):
            if frame.command == 'PWM':
                return t, frame.values[0]
        return None

    def commands(self, name):
        """Firmware times at which command ``name`` was received."""
        return [t for t, f in self.received if f.command == name]


def _floats(text, n, what):
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{what}: {text!r} is not {n} comma-separated numbers')
    if len(values) != n or not all(map(math.isfinite, values)):
        raise argparse.ArgumentTypeError(f'{what}: need {n} finite numbers, got {text!r}')
    return values


def main(argv=None):
    p = argparse.ArgumentParser(
        prog='firmware_emulator',
        description='Emulate the plant\'s Arduino Due firmware (protocol v%d) on a '
                    'pseudo-terminal; '
                    'run serial_bridge with port:=<the printed path>.' % PROTOCOL_VERSION)
    p.add_argument('--model', default='utfpr2022', help='plant model (shipped name or YAML path)')
    p.add_argument('--effect', action='append', default=[], metavar='ID[:NAME=VALUE,...]',
                   help='add a physical effect to the model, e.g. cart_coulomb:b_c=0.3 '
                        '(repeatable)')
    p.add_argument('--initial-state', type=lambda s: _floats(s, 4, '--initial-state'),
                   help='x m, xdot m/s, theta rad, thetadot rad/s (default: mid-rail, upright)')
    p.add_argument('--noise', type=lambda s: _floats(s, 2, '--noise'), default=None,
                   help='sensor noise std: x m, theta rad')
    p.add_argument('--seed', type=int, default=None)
    p.add_argument('--link', default=None, help='also create this symlink to the pty')
    p.add_argument('--garbage-rate', type=float, default=0.0,
                   help='probability per INFO of a burst of garbage bytes (fault injection)')
    p.add_argument('--drop-rate', type=float, default=0.0,
                   help='probability per INFO of not sending it (fault injection)')
    p.add_argument('--jitter', type=float, default=0.0,
                   help='each INFO leaves up to this many s late (uniform, fault injection)')
    p.add_argument('--drift', type=float, default=0.0,
                   help='the firmware clock runs this many ppm fast')
    p.add_argument('--lockstep', type=float, default=0.0, metavar='S',
                   help='tests on a loaded machine only: wait up to S s for the host\'s answer to '
                        'each INFO while it drives the motor, so host stalls pause the plant '
                        '(default 0: real time, as the board runs)')
    p.add_argument('--protocol', type=int, choices=(1, 2), default=PROTOCOL_VERSION,
                   help='protocol version to speak (1: an old firmware, no CRC, no heartbeat)')
    args = p.parse_args(argv)
    if not 0.0 <= args.lockstep <= 60.0:
        p.error('--lockstep must be within [0, 60] s')
    if not 0.0 <= args.jitter <= 0.05:
        p.error('--jitter must be within [0, 0.05] s')
    for name in ('garbage_rate', 'drop_rate'):
        if not 0.0 <= getattr(args, name) <= 1.0:
            p.error(f'--{name.replace("_", "-")} must be within [0, 1]')
    try:
        model = load_model(args.model).with_effects(*[parse_effect(e) for e in args.effect])
    except (ValueError, KeyError) as exc:
        p.error(str(exc))
    emu = FirmwareEmulator(model, args.initial_state, noise=args.noise, seed=args.seed,
                           garbage_rate=args.garbage_rate, drop_rate=args.drop_rate,
                           link=args.link, jitter=args.jitter, drift=args.drift,
                           protocol=args.protocol, lockstep=args.lockstep)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if started with SIGINT ignored
    where = f'{emu.port} (link {args.link})' if args.link else emu.port
    effects = ', '.join(e.id for e in emu.model.effects) or 'none'
    print(f'firmware emulator, protocol v{emu.protocol}, model {emu.model.name} '
          f'(effects: {effects}): '
          f'serving on {where}', flush=True)
    emu.start()
    try:
        while not stop.wait(1.0):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        emu.close()
    print('firmware emulator stopped', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
