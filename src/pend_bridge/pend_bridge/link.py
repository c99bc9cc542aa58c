"""The serial port side of the bridge (no ROS): connect, reconnect, read frames, send frames.

:class:`SerialLink` owns a pyserial port and a reader thread. The thread opens the port (retrying
every ``reconnect_period`` s while it is missing or cannot be opened), reads whatever arrives,
feeds it to a :class:`~pend_bridge.protocol.FrameParser` and hands every good frame to
``on_frame(frame)``. A read or write error (cable pulled, board reset, emulator gone) closes the
port and the thread goes back to reconnecting. ``on_connect()`` runs after each successful open,
in the reader thread, before any frame of the new connection is delivered. With
``heartbeat_period`` the reader thread also sends ``<HB>`` that often while the port is open,
each once the line has been quiet for :data:`HB_QUIET` s (a few ms after the last bytes read: in
the middle of a firmware period, not in the span between an INFO and the PWM answering it, where
its write and the firmware's read of it competed with the control cycle), at most
:data:`HB_LATEST` s after it fell due.

pyserial opens, configures and closes the port; reads and writes go to its file descriptor
directly (``select`` + ``os.read`` of whatever is there, ``os.write``), because this is the
latency path of every control cycle (bench/bridge_latency.py): pyserial's ``read(max(1,
in_waiting))`` took two passes of the reader loop per frame (the first returned the ``<`` alone)
with an ioctl, Timeout objects and a ``select`` each, and its ``write`` a ``select`` after every
write. A write the port does not take whole (a full output buffer) still goes through pyserial's,
with its write timeout.
"""
import os
import select
import threading
import time

import serial

from .protocol import FrameParser, encode

HB_QUIET = 0.004
"""s of silence on the line after which a due heartbeat goes out."""
HB_LATEST = 0.03
"""s after it fell due a heartbeat goes out, quiet line or not (the firmware waits 0.5 s)."""

NO_PORT = 'no port'
CLOSED = 'closed'
OPEN = 'open'


class SerialLink:
    """Thread-safe serial link; ``send(command, *values)`` returns False if the port is closed."""

    def __init__(self, on_frame, on_connect=None, *, port='', baud=115200, reconnect_period=1.0,
                 read_timeout=0.02, heartbeat_period=None):
        self.on_frame = on_frame
        self.on_connect = on_connect
        self.port, self.baud = port, int(baud)
        self.reconnect_period = float(reconnect_period)
        self.read_timeout = float(read_timeout)
        # the heartbeat goes out from the reader thread, not from a ROS timer: a busy executor
        # must not starve the firmware's host watchdog
        self.heartbeat_period = heartbeat_period
        self._next_hb = 0.0
        self._last_rx = 0.0              # monotonic s of the last bytes read
        self.parser = FrameParser()
        self.error = ''                  # why the port is not open, or the last I/O error
        self.opens = 0                   # successful opens (reconnections + 1)
        self.callback_errors = 0         # exceptions caught in the reader (port reopened)
        self._ser = None
        self._write_lock = threading.Lock()
        self._running = False
        self._thread = None
        self._next_try = 0.0
        self._reconfigure = False

    @property
    def state(self):
        if not self.port:
            return NO_PORT
        return OPEN if self._ser is not None else CLOSED

    def configure(self, port=None, baud=None):
        """Change the port and/or baud rate; the link reconnects."""
        if port is not None:
            self.port = port
        if baud is not None:
            self.baud = int(baud)
        self._reconfigure = True
        self._next_try = 0.0

    def start(self):
        self._running = True
        self._thread = threading.Thread(target=self._run, name='serial-reader', daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._close('stopped')

    def send(self, command, *values):
        """Encode and write one frame; False if the port is closed or the write failed. A frame
        that cannot be encoded raises FrameError (check values before they get here)."""
        return self.send_raw(encode(command, *values))

    def send_raw(self, data):
        """Write already-encoded bytes (version negotiation); False if closed or failed."""
        with self._write_lock:
            ser = self._ser
            if ser is None:
                return False
            try:
                try:
                    n = os.write(ser.fd, data)
                except BlockingIOError:
                    n = 0
                if n < len(data):        # the output buffer is full: wait (write_timeout)
                    ser.write(data[n:])
                return True
            except (serial.SerialException, OSError) as exc:
                self.error = f'write failed: {exc}'
                return False

    def _close(self, why):
        with self._write_lock:
            ser, self._ser = self._ser, None
        if ser is not None:
            self.error = why
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass

    def _open(self):
        now = time.monotonic()
        if not self.port:
            self.error = 'no port set (parameter port)'
            time.sleep(0.05)
            return
        if now < self._next_try:
            time.sleep(min(0.05, self._next_try - now))
            return
        self._next_try = now + self.reconnect_period
        try:
            ser = serial.Serial(self.port, self.baud, timeout=self.read_timeout,
                                write_timeout=0.5)
            ser.reset_input_buffer()     # an unplug right now fails here: retry, do not die
        except (serial.SerialException, OSError, ValueError, TypeError) as exc:
            self.error = f'cannot open {self.port}: {exc}'
            return
        self.parser.discard_partial()
        with self._write_lock:
            self._ser = ser
        self.opens += 1
        self.error = ''
        if self.on_connect is not None:
            self.on_connect()

    def _run(self):
        # The reader must outlive anything a frame or a callback can throw: a dead reader never
        # reconnects, and the bridge would sit on a silent port.
        while self._running:
            try:
                self._cycle()
            except Exception as exc:     # noqa: BLE001 - reported, the port reopened
                self.callback_errors += 1
                self._close(f'reader error: {type(exc).__name__}: {exc}')
                time.sleep(0.05)

    def _cycle(self):
        """One pass of the reader loop: (re)open, or read and deliver frames."""
        if self._reconfigure:
            self._reconfigure = False
            self._close('reconfigured')
        ser = self._ser
        if ser is None:
            self._open()
            return
        timeout = self.read_timeout
        if self.heartbeat_period:
            now = time.monotonic()
            if now >= self._next_hb:
                quiet_at = self._last_rx + HB_QUIET
                if now >= quiet_at or now >= self._next_hb + HB_LATEST:
                    self._next_hb = now + self.heartbeat_period
                    self.send('HB')
                else:                    # due: wait (for data) until the line is quiet
                    timeout = min(timeout, quiet_at - now)
        try:
            fd = ser.fd
            if not select.select([fd], [], [], timeout)[0]:
                return
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:      # readiness without data (spurious): read again
                return
            if not data:                 # readable but empty: the device went away (pyserial's rule)
                raise serial.SerialException('device reports readiness to read but returned no data')
            self._last_rx = time.monotonic()
        except (serial.SerialException, OSError, TypeError, ValueError) as exc:
            self._close(f'read failed: {exc}')
            return
        if data:
            for frame in self.parser.feed(data):
                self.on_frame(frame)
