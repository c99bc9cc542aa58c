"""The serial protocol between a host and the Arduino Due firmware of the plant, version 1.

Frames are ASCII ``<COMMAND#DATA>`` (thesis Appendix B.6): ``<`` and ``>`` delimit a frame, ``#``
separates the command from its data, ``,`` separates data fields. Commands without data are sent
as ``<COMMAND>``. Values are in the plant's percent units (see :mod:`pend_plant.units`); nothing
here converts to SI. The thesis fixes the commands but not the layout of the INFO and GAIN data;
this module defines it and :data:`PROTOCOL_VERSION` versions it (docs/bridge.md is the
reference). A change of any field list, unit or meaning increments the version.

Host -> firmware: START, STOP, VER, SETX, SET0, SPX, POSX, FAN_SPD, PWM, CTRL, GAIN.
Firmware -> host: VER (answer to START and VER), INFO (every Ts), GAIN (echo of the gains).

:class:`FrameParser` turns arbitrary byte chunks into frames, counting and skipping anything
malformed without losing the good frames around it.
"""
from collections import Counter
from dataclasses import dataclass
import enum
import math
import re

PROTOCOL_VERSION = 1
"""Version of the frame set and field layouts below."""

MAX_FRAME_LEN = 128
"""Longest frame body (between ``<`` and ``>``) accepted, bytes; longer input is garbage."""

SEQ_MODULUS = 2 ** 32
"""INFO ``seq`` and ``t_ms`` are unsigned 32-bit counters that wrap to 0."""

_FLOAT = re.compile(r'^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$')
_INT = re.compile(r'^[+-]?\d+$')
_NAME = re.compile(r'^[A-Z][A-Z0-9_]*$')


class FrameError(ValueError):
    """A frame that does not follow the protocol; the message says why."""


@dataclass(frozen=True)
class Field:
    """One data field: name, unit, ``int`` or ``float``, decimals sent, accepted [lo, hi]."""

    name: str
    unit: str
    kind: str = 'float'
    decimals: int = 2
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ''

    def format(self, value):
        value = float(value)
        if not math.isfinite(value):
            raise FrameError(f'{self.name} = {value} is not finite')
        if self.kind == 'int':
            if value != int(value):
                raise FrameError(f'{self.name} must be an integer, got {value}')
            text = str(int(value))
        else:
            text = f'{value:.{self.decimals}f}'
        self.check(float(text))
        return text

    def parse(self, text):
        if self.kind == 'int':
            if not _INT.match(text):
                raise FrameError(f'{self.name}: {text!r} is not an integer')
            value = int(text)
        else:
            if not _FLOAT.match(text):
                raise FrameError(f'{self.name}: {text!r} is not a number')
            value = float(text)
            if not math.isfinite(value):
                raise FrameError(f'{self.name}: {text!r} is not finite')
        self.check(value)
        return value

    def check(self, value):
        if not self.lo <= value <= self.hi:
            raise FrameError(f'{self.name} = {value} outside [{self.lo}, {self.hi}] {self.unit}')


@dataclass(frozen=True)
class Command:
    """A frame type: its name, who sends it (``host``, ``firmware`` or ``both``) and its fields."""

    name: str
    sender: str
    fields: tuple
    doc: str


def _gain_fields():
    out = []
    for loop in ('inner', 'outer'):
        for gain, unit in (('kp', '%/%'), ('ki', '%/(% s)'), ('kd', '% s/%'), ('tf', 's')):
            out.append(Field(f'{loop}_{gain}', unit, decimals=4,
                             lo=1e-4 if gain == 'tf' else -math.inf, doc=f'{loop} loop {gain}'))
    return tuple(out)


INFO_FIELDS = (
    Field('seq', '', 'int', lo=0, hi=SEQ_MODULUS - 1, doc='INFO counter, +1 per frame, wraps'),
    Field('t_ms', 'ms', 'int', lo=0, hi=SEQ_MODULUS - 1, doc='firmware time of the sample'),
    Field('x_pct', '% rail', decimals=3, doc='cart position, 0 = left end'),
    Field('theta_pct', '% of 180 deg', decimals=3, lo=-100.0, hi=100.0,
          doc='pole angle, 0 upright, +-100 hanging'),
    Field('pwm_pct', '% PWM', decimals=2, lo=-100.0, hi=100.0, doc='PWM applied over the next Ts'),
    Field('setpoint_pct', '% rail', decimals=2, doc='cart set-point of the on-board controller'),
    Field('flags', '', 'int', lo=0, hi=255, doc='bit field, see Flags'),
)

GAIN_FIELDS = _gain_fields()

COMMANDS = {c.name: c for c in (
    Command('START', 'host', (),
            'host connected: arm the plant (isConnected); answered by VER and GAIN'),
    Command('STOP', 'host', (), 'host disconnected: motor off, on-board control off'),
    Command('VER', 'both', (Field('version', '', 'int', lo=0, hi=9999),),
            'host: query (no data); firmware: its PROTOCOL_VERSION'),
    Command('SETX', 'host', (), 'reference (zero) the cart encoder'),
    Command('SET0', 'host', (), 'reference the pole encoder'),
    Command('SPX', 'host', (Field('setpoint_pct', '% rail', decimals=2, lo=0.0, hi=100.0),),
            'cart set-point of the on-board controller'),
    Command('POSX', 'host', (Field('position_pct', '% rail', decimals=2, lo=0.0, hi=100.0),),
            'move the cart to a position (control off)'),
    Command('FAN_SPD', 'host', (Field('fan_pct', '% PWM', 'int', lo=0, hi=100),), 'fan PWM'),
    Command('PWM', 'host', (Field('pwm_pct', '% PWM', decimals=2, lo=-100.0, hi=100.0),),
            'host-driven motor PWM, applied only while fresh (firmware watchdog)'),
    Command('CTRL', 'host', (Field('on', '', 'int', lo=0, hi=1),), 'on-board cascade PI-DF off/on'),
    Command('GAIN', 'both', GAIN_FIELDS, 'cascade PI-DF gains: inner (theta) then outer (x)'),
    Command('INFO', 'firmware', INFO_FIELDS, 'plant information, every Ts'),
)}


class Flags(enum.IntFlag):
    """INFO ``flags`` bits (firmware flags of thesis Quadro 2, plus the host-PWM state)."""

    CONNECTED = 1      # isConnected: START received, no STOP since
    CONTROL_ON = 2     # controlOn: on-board cascade PI-DF running
    ABLE = 4           # isAble: encoders referenced and plant inside the operating limits
    MANUAL = 8         # isManual: cart moving to a POSX position
    REF_X = 16         # isREFX: cart encoder referenced
    REF_THETA = 32     # isREFT1: pole encoder referenced
    PWM_FRESH = 64     # a host PWM frame arrived within the firmware watchdog time
    LIMIT_TRIP = 128   # the motor was stopped by checkLimits() since the last START


@dataclass(frozen=True)
class Frame:
    """A decoded frame: command name and its values (ints or floats, in field order)."""

    command: str
    values: tuple = ()

    def encode(self):
        return encode(self.command, *self.values)

    def as_dict(self):
        return {f.name: v for f, v in zip(COMMANDS[self.command].fields, self.values)}


def _allows_empty(command):
    return command.name == 'VER'


def encode(command, *values):
    """``<COMMAND#v1,v2,...>`` as ASCII bytes, each value formatted as its field says."""
    spec = COMMANDS.get(command)
    if spec is None:
        raise FrameError(f'unknown command {command!r}')
    if len(values) != len(spec.fields) and not (_allows_empty(spec) and not values):
        raise FrameError(f'{command} takes {len(spec.fields)} values, got {len(values)}')
    if not values:
        return f'<{command}>'.encode('ascii')
    data = ','.join(f.format(v) for f, v in zip(spec.fields, values))
    return f'<{command}#{data}>'.encode('ascii')


def decode(body):
    """Frame from the text between ``<`` and ``>`` (str or bytes); raise FrameError."""
    if isinstance(body, (bytes, bytearray)):
        try:
            body = bytes(body).decode('ascii')
        except UnicodeDecodeError:
            raise FrameError('non-ASCII bytes in frame') from None
    if len(body) > MAX_FRAME_LEN:
        raise FrameError(f'frame longer than {MAX_FRAME_LEN} bytes')
    name, sep, data = body.partition('#')
    if not _NAME.match(name):
        raise FrameError(f'bad command name {name!r}')
    spec = COMMANDS.get(name)
    if spec is None:
        raise FrameError(f'unknown command {name!r}')
    texts = data.split(',') if data else []
    if not texts and (not spec.fields or _allows_empty(spec)):
        return Frame(name, ())
    if len(texts) != len(spec.fields):
        raise FrameError(f'{name} needs {len(spec.fields)} fields, got {len(texts)}')
    return Frame(name, tuple(f.parse(t.strip()) for f, t in zip(spec.fields, texts)))


class FrameParser:
    """Streaming parser: ``feed(chunk)`` returns the complete frames the chunk finished.

    Bytes outside ``<...>`` are skipped (``skipped_bytes``; CR, LF and spaces between frames are
    ignored silently). A frame that fails :func:`decode`, a ``<`` that restarts an unfinished
    frame (a truncated frame) and a body longer than :data:`MAX_FRAME_LEN` count as ``malformed``
    (``errors`` counts the reasons, ``last_error`` keeps the latest). Never raises on input.
    """

    def __init__(self):
        self._buf = bytearray()
        self._in_frame = False
        self.frames = 0
        self.malformed = 0
        self.skipped_bytes = 0
        self.errors = Counter()
        self.last_error = ''

    def _bad(self, reason):
        self.malformed += 1
        self.errors[reason.split(':')[0].split(' =')[0][:40]] += 1
        self.last_error = reason

    def feed(self, chunk):
        out = []
        for byte in bytes(chunk):
            if byte == 0x3C:                       # '<'
                if self._in_frame:
                    self._bad(f'truncated frame {bytes(self._buf[:20])!r}')
                self._buf.clear()
                self._in_frame = True
            elif not self._in_frame:
                if byte not in b'\r\n \t':
                    self.skipped_bytes += 1
            elif byte == 0x3E:                     # '>'
                self._in_frame = False
                try:
                    out.append(decode(self._buf))
                    self.frames += 1
                except FrameError as exc:
                    self._bad(str(exc))
                self._buf.clear()
            elif len(self._buf) >= MAX_FRAME_LEN:
                self._bad(f'frame longer than {MAX_FRAME_LEN} bytes')
                self._buf.clear()
                self._in_frame = False
                self.skipped_bytes += 1
            else:
                self._buf.append(byte)
        return out

    def discard_partial(self):
        """Forget an unfinished frame (after a reconnection), keeping the counters."""
        self._buf.clear()
        self._in_frame = False

    def stats(self):
        return {'frames_ok': self.frames, 'frames_malformed': self.malformed,
                'bytes_skipped': self.skipped_bytes}


@dataclass(frozen=True)
class Info:
    """An INFO frame in the plant's units (percent; SI conversion is the bridge's job)."""

    seq: int
    t_ms: int
    x_pct: float
    theta_pct: float
    pwm_pct: float
    setpoint_pct: float
    flags: Flags

    @classmethod
    def from_frame(cls, frame):
        if frame.command != 'INFO':
            raise FrameError(f'not an INFO frame: {frame.command}')
        d = frame.as_dict()
        d['flags'] = Flags(d['flags'])
        return cls(**d)

    def frame(self):
        return Frame('INFO', (self.seq, self.t_ms, self.x_pct, self.theta_pct, self.pwm_pct,
                              self.setpoint_pct, int(self.flags)))

    def encode(self):
        return self.frame().encode()


def flag_names(flags):
    """Names of the set bits, e.g. ``['CONNECTED', 'REF_X']``."""
    return [f.name for f in Flags if f in Flags(flags)]
