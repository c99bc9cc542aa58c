"""The serial protocol between a host and the Arduino Due firmware of the plant, version 2.

Frames are ASCII ``<COMMAND#DATA*CRC>`` (thesis Appendix B.6, plus a checksum): ``<`` and ``>``
delimit a frame, ``#`` separates the command from its data, ``,`` separates data fields, ``*``
precedes the CRC: four upper-case hex digits of CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over
the bytes between ``<`` and ``*``. Commands without data are sent as ``<COMMAND*CRC>``. Values are
in the plant's percent units (see :mod:`pend_plant.units`); nothing here converts to SI. This
module defines the field layouts and :data:`PROTOCOL_VERSION` versions them (docs/bridge.md is the
reference; the firmware's C++ in ``firmware/`` implements the same, checked against the shared
test vectors ``pend_bridge/vectors.json``). A change of any field list, unit or meaning increments
the version.

Version 1 had no CRC (a flipped digit in ``<PWM#10.00>`` was a valid 90 %), no heartbeat and
unbounded fields. For negotiation only, a ``VER`` frame is accepted without a CRC, so a host
recognises a v1 firmware (``<VER#1>``) and refuses it by name instead of driving it.

Host -> firmware: START, STOP, VER, SETX, SET0, SPX, POSX, FAN_SPD, PWM, CTRL, GAIN, HB, RESET.
Firmware -> host: VER (answer to START and VER), INFO (every Ts), GAIN (echo of the gains).

:class:`FrameParser` turns arbitrary byte chunks into frames, counting and skipping anything
malformed without losing the good frames around it; its error counters are keyed by a fixed set of
reasons (:data:`REASONS`), so they stay bounded on any line.
"""
import binascii
import enum
import math
import re
from dataclasses import dataclass

PROTOCOL_VERSION = 2
"""Version of the frame set, field layouts and framing below."""

MAX_FRAME_LEN = 128
"""Longest frame body (between ``<`` and ``>``, CRC included) accepted, bytes; longer input is
garbage, and :func:`encode` refuses to make such a frame."""

SEQ_MODULUS = 2 ** 32
"""INFO ``seq`` and ``t_ms`` are unsigned 32-bit counters that wrap to 0."""

GAIN_MAX = 1e4
"""Largest |gain| a GAIN frame carries (the thesis' gains are below 500)."""

HEARTBEAT_TIMEOUT = 0.5
"""s without a host frame after which the firmware stops every motion (v2; the host sends HB)."""

REASONS = ('crc', 'no_crc', 'syntax', 'unknown_command', 'field_count', 'field_value',
           'truncated', 'too_long')
"""Why a frame was malformed: the keys of :attr:`FrameParser.errors`."""

_FLOAT = re.compile(r'^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$')
_INT = re.compile(r'^[+-]?\d+$')
_NAME = re.compile(r'^[A-Z][A-Z0-9_]*$')
_CRC = re.compile(r'^[0-9A-F]{4}$')


class FrameError(ValueError):
    """A frame that does not follow the protocol; the message says why, ``reason`` is one of
    :data:`REASONS` (or ``'encode'`` for a frame this side refuses to send)."""

    def __init__(self, message, reason='field_value'):
        super().__init__(message)
        self.reason = reason


def _crc_table():
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data):
    """CRC-16/CCITT-FALSE of ``data`` (bytes): poly 0x1021, init 0xFFFF, no reflection, no xor-out.

    ``crc16(b'123456789') == 0x29B1`` (the catalogue check value). Computed by
    ``binascii.crc_hqx`` (C; the same polynomial, unreflected, started at 0xFFFF): this runs on every
    frame of the control cycle. :func:`crc16_table` is the byte-wise table form the firmware uses."""
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def crc16_table(data):
    """:func:`crc16` the firmware's way, one table look-up per byte (the reference it is tested
    against)."""
    crc = 0xFFFF
    for byte in bytes(data):
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ byte]
    return crc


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
            raise FrameError(f'{self.name} = {value} is not finite', 'encode')
        if self.kind == 'int':
            if value != int(value):
                raise FrameError(f'{self.name} must be an integer, got {value}', 'encode')
            text = str(int(value))
        else:
            text = f'{value:.{self.decimals}f}'
        try:
            self.check(float(text))
        except FrameError as exc:       # the receiver would drop it: refuse to send it
            raise FrameError(str(exc), 'encode') from None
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
            lo, hi = (1e-4, 100.0) if gain == 'tf' else (-GAIN_MAX, GAIN_MAX)
            out.append(Field(f'{loop}_{gain}', unit, decimals=4, lo=lo, hi=hi,
                             doc=f'{loop} loop {gain}'))
    return tuple(out)


INFO_FIELDS = (
    Field('seq', '', 'int', lo=0, hi=SEQ_MODULUS - 1, doc='INFO counter, +1 per frame, wraps'),
    Field('t_ms', 'ms', 'int', lo=0, hi=SEQ_MODULUS - 1, doc='firmware time of the sample'),
    Field('x_pct', '% rail', decimals=3, lo=-200.0, hi=200.0,
          doc='cart position, 0 = left end (relative to power-up until referenced)'),
    Field('theta_pct', '% of 180 deg', decimals=3, lo=-100.0, hi=100.0,
          doc='pole angle, 0 upright, +-100 hanging'),
    Field('pwm_pct', '% PWM', decimals=2, lo=-100.0, hi=100.0, doc='PWM applied over the next Ts'),
    Field('setpoint_pct', '% rail', decimals=2, lo=0.0, hi=100.0,
          doc='cart set-point of the on-board controller'),
    Field('flags', '', 'int', lo=0, hi=0xFFFF, doc='bit field, see Flags'),
)

GAIN_FIELDS = _gain_fields()

COMMANDS = {c.name: c for c in (
    Command('START', 'host', (),
            'host connected: arm the plant (isConnected); answered by VER and GAIN; does not '
            'clear LIMIT_TRIP'),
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
    Command('HB', 'host', (), f'host heartbeat: without a host frame for {HEARTBEAT_TIMEOUT} s the '
            'firmware stops every motion (host PWM, on-board control, POSX) and sets HOST_LOST'),
    Command('RESET', 'host', (), 'clear LIMIT_TRIP and HOST_LOST (the only way to clear them)'),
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
    LIMIT_TRIP = 128   # the motor was stopped by checkLimits(); latched until RESET
    HOST_LOST = 256    # no host frame for HEARTBEAT_TIMEOUT: every motion stopped; until RESET


@dataclass(frozen=True)
class Frame:
    """A decoded frame: command name and its values (ints or floats, in field order)."""

    command: str
    values: tuple = ()

    def encode(self, version=PROTOCOL_VERSION):
        return encode(self.command, *self.values, version=version)

    def as_dict(self):
        return {f.name: v for f, v in zip(COMMANDS[self.command].fields, self.values)}


def _allows_empty(command):
    return command.name == 'VER'


def encode(command, *values, version=PROTOCOL_VERSION):
    """``<COMMAND#v1,v2,...*CRC>`` as ASCII bytes, each value formatted as its field says.

    Raises FrameError for an unknown command, a wrong number of values, a value its field would
    refuse on the other side (out of range, not finite, not an integer) and a frame longer than
    :data:`MAX_FRAME_LEN`. ``version=1`` leaves out the CRC (to emulate or test a v1 peer)."""
    spec = COMMANDS.get(command)
    if spec is None:
        raise FrameError(f'unknown command {command!r}', 'encode')
    if len(values) != len(spec.fields) and not (_allows_empty(spec) and not values):
        raise FrameError(f'{command} takes {len(spec.fields)} values, got {len(values)}', 'encode')
    body = command
    if values:
        body += '#' + ','.join(f.format(v) for f, v in zip(spec.fields, values))
    if version >= 2:
        body += f'*{crc16(body.encode("ascii")):04X}'
    if len(body) > MAX_FRAME_LEN:
        raise FrameError(f'{command} frame of {len(body)} bytes exceeds {MAX_FRAME_LEN}', 'encode')
    return f'<{body}>'.encode('ascii')


def decode(body, version=PROTOCOL_VERSION):
    """Frame from the bytes between ``<`` and ``>`` (str or bytes); raise FrameError.

    Version 2: the body must end in ``*CRC`` and the CRC must match, except a ``VER`` frame
    (negotiation with a v1 peer)."""
    if isinstance(body, (bytes, bytearray)):
        try:
            body = bytes(body).decode('ascii')
        except UnicodeDecodeError:
            raise FrameError('non-ASCII bytes in frame', 'syntax') from None
    if len(body) > MAX_FRAME_LEN:
        raise FrameError(f'frame longer than {MAX_FRAME_LEN} bytes', 'too_long')
    if version >= 2:
        payload, star, crc = body.rpartition('*')
        if not star:
            if not (body == 'VER' or body.startswith('VER#')):
                raise FrameError(f'no CRC in {body[:20]!r}', 'no_crc')
        elif not _CRC.match(crc):
            raise FrameError(f'bad CRC field {crc[:8]!r}', 'crc')
        elif int(crc, 16) != crc16(payload.encode('ascii')):
            raise FrameError(f'CRC mismatch in {payload[:20]!r}', 'crc')
        else:
            body = payload
    name, sep, data = body.partition('#')
    if not _NAME.match(name):
        raise FrameError(f'bad command name {name[:20]!r}', 'syntax')
    spec = COMMANDS.get(name)
    if spec is None:
        raise FrameError(f'unknown command {name!r}', 'unknown_command')
    texts = data.split(',') if data else []
    if not texts and (not spec.fields or _allows_empty(spec)):
        return Frame(name, ())
    if len(texts) != len(spec.fields):
        raise FrameError(f'{name} needs {len(spec.fields)} fields, got {len(texts)}',
                         'field_count')
    return Frame(name, tuple(f.parse(t.strip()) for f, t in zip(spec.fields, texts)))


class FrameParser:
    """Streaming parser: ``feed(chunk)`` returns the complete frames the chunk finished.

    Bytes outside ``<...>`` are skipped (``skipped_bytes``; CR, LF and spaces between frames are
    ignored silently). A frame that fails :func:`decode`, a ``<`` that restarts an unfinished
    frame (``truncated``) and a body longer than :data:`MAX_FRAME_LEN` (``too_long``) count as
    ``malformed``; ``errors`` counts them per reason (the fixed keys of :data:`REASONS`, so it
    stays bounded), ``last_error`` keeps the latest message. Never raises on input.
    """

    def __init__(self, version=PROTOCOL_VERSION):
        self.version = version
        self._buf = bytearray()
        self._in_frame = False
        self.frames = 0
        self.malformed = 0
        self.skipped_bytes = 0
        self.errors = dict.fromkeys(REASONS, 0)
        self.last_error = ''

    def _bad(self, reason, message):
        self.malformed += 1
        self.errors[reason] += 1
        self.last_error = message

    def feed(self, chunk):
        # Whole runs of bytes at a time (bytes.find, slices): the same outcome, frames and counters
        # as :meth:`feed_bytewise`, which takes one byte per step (test_protocol checks the two
        # agree), at a fraction of the cost per frame on the control cycle's path.
        data = bytes(chunk)
        out, i, n, buf = [], 0, len(data), self._buf
        while i < n:
            if not self._in_frame:
                j = data.find(b'<', i)
                end = n if j < 0 else j
                if end > i:                        # between frames: all but CR, LF, space, tab
                    gap = data[i:end]
                    self.skipped_bytes += len(gap.translate(None, b'\r\n \t'))
                if j < 0:
                    break
                buf.clear()
                self._in_frame = True
                i = j + 1
                continue
            lt, gt = data.find(b'<', i), data.find(b'>', i)
            lt, gt = n if lt < 0 else lt, n if gt < 0 else gt
            stop = lt if lt < gt else gt
            room = MAX_FRAME_LEN - len(buf)
            if stop - i > room:                    # the byte after the room overflows the body
                buf += data[i:i + room]
                self._bad('too_long', f'frame longer than {MAX_FRAME_LEN} bytes')
                buf.clear()
                self._in_frame = False
                self.skipped_bytes += 1
                i += room + 1
                continue
            buf += data[i:stop]
            if stop == n:
                break
            if stop == lt:                         # '<' restarts an unfinished frame
                self._bad('truncated', f'truncated frame {bytes(buf[:20])!r}')
                buf.clear()
            else:                                  # '>'
                self._in_frame = False
                try:
                    out.append(decode(buf, self.version))
                    self.frames += 1
                except FrameError as exc:
                    self._bad(exc.reason if exc.reason in self.errors else 'syntax', str(exc))
                buf.clear()
            i = stop + 1
        return out

    def feed_bytewise(self, chunk):
        """:meth:`feed` one byte per step: the reference :meth:`feed` is tested against."""
        out = []
        for byte in bytes(chunk):
            if byte == 0x3C:                       # '<'
                if self._in_frame:
                    self._bad('truncated', f'truncated frame {bytes(self._buf[:20])!r}')
                self._buf.clear()
                self._in_frame = True
            elif not self._in_frame:
                if byte not in b'\r\n \t':
                    self.skipped_bytes += 1
            elif byte == 0x3E:                     # '>'
                self._in_frame = False
                try:
                    out.append(decode(self._buf, self.version))
                    self.frames += 1
                except FrameError as exc:
                    self._bad(exc.reason if exc.reason in self.errors else 'syntax', str(exc))
                self._buf.clear()
            elif len(self._buf) >= MAX_FRAME_LEN:
                self._bad('too_long', f'frame longer than {MAX_FRAME_LEN} bytes')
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

    def encode(self, version=PROTOCOL_VERSION):
        return self.frame().encode(version)


def flag_names(flags):
    """Names of the set bits, e.g. ``['CONNECTED', 'REF_X']``."""
    return [f.name for f in Flags if f in Flags(flags)]
