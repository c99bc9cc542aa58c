"""The console's web side (no ROS): one HTTP + WebSocket server (``websockets``) in a thread of
its own, beside the rclpy executor.

* ``GET /`` and the files of ``static/``: the page (plain HTML, CSS, JavaScript, no build step);
* ``GET /report``: the identifier's last diagnosis report (HTML), ``GET /report/NAME`` the files
  beside it (its figures) - nothing else from the disk is served;
* ``/ws``: the WebSocket. To the page: ``hello`` (its id, the units' factors, the last 30 s),
  then ``data`` at ``rate_hz`` (new samples; the status every 4th time and after each
  request) and ``prediction`` when the model
  overlay is recomputed; from the page: requests ``{"op": ..., "id": n, ...}`` answered by
  ``result`` ``{"id", "op", "ok", "message"}`` (see :func:`pend_console.core.check_request`).
"""
import asyncio
import itertools
import json
import mimetypes
import os
import threading
import time

from websockets.asyncio.server import broadcast, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Response

from pend_plant.model import shipped_models

from .core import CommandError, check_request, display_factors

STATIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'static')


def _response(status, body, ctype='text/plain; charset=utf-8'):
    if isinstance(body, str):
        body = body.encode()
    return Response(status, {200: 'OK', 404: 'Not Found'}.get(status, 'Error'),
                    Headers([('Content-Type', ctype), ('Content-Length', str(len(body))),
                             ('Cache-Control', 'no-store')]), body)


class WebServer:
    """Serves the page for ``state`` (:class:`pend_console.core.State`) on ``host:port`` (0: a
    free port, see :attr:`port` after :meth:`start`). ``act(client, op, args)`` is a coroutine
    function doing a checked request in the graph and returning (ok, message)."""

    def __init__(self, state, act, host='127.0.0.1', port=8080, rate_hz=25.0, static_dir=STATIC):
        self.state, self.act = state, act
        self.host, self.port, self.period = host, int(port), 1.0 / float(rate_hz)
        self.static_dir = static_dir
        self.connections = {}
        self._ids = itertools.count(1)
        self._seq = 0
        self._prediction = None          # the last overlay message (JSON text)
        self._answered = False
        self._loop = None
        self._stop = None
        self._thread = None
        self._ready = threading.Event()
        self.error = None

    # ----------------------------------------------------------------------- lifecycle
    def start(self, timeout=10.0):
        self._thread = threading.Thread(target=self._run, name='console-web', daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout) or self.error:
            raise OSError(f'console web server did not start on {self.host}:{self.port}: {self.error}')
        return self.port

    def stop(self):
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self):
        try:
            asyncio.run(self._main())
        except Exception as err:           # e.g. the port is taken: start() reports it
            self.error = err
            self._ready.set()

    async def _main(self):
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        async with serve(self._client, self.host, self.port, process_request=self._http,
                         compression=None, max_size=2 ** 16) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            ticker = asyncio.create_task(self._tick())
            await self._stop.wait()
            ticker.cancel()

    # ----------------------------------------------------------------------- HTTP
    def _http(self, connection, request):
        path = request.path.split('?')[0]
        if path == '/ws':
            return None                         # go on with the WebSocket handshake
        if path == '/':
            path = '/index.html'
        if path == '/report' or path.startswith('/report/'):
            return self._report(path)
        name = os.path.basename(path)
        full = os.path.join(self.static_dir, name)
        if path != '/' + name or not os.path.isfile(full):
            return _response(404, f'no such page: {path}')
        with open(full, 'rb') as f:
            body = f.read()
        ctype = mimetypes.guess_type(name)[0] or 'application/octet-stream'
        if ctype.startswith('text/') or ctype.endswith('javascript'):
            ctype += '; charset=utf-8'
        return _response(200, body, ctype)

    def _report(self, path):
        with self.state.lock:
            report = self.state.identifier.get('report')
        if not report or not os.path.isfile(report):
            return _response(404, 'no diagnosis report yet: run an experiment, then diagnose')
        full = report if path == '/report' else os.path.join(os.path.dirname(report),
                                                              os.path.basename(path))
        if not os.path.isfile(full):
            return _response(404, f'no such file beside the report: {os.path.basename(path)}')
        with open(full, 'rb') as f:
            body = f.read()
        return _response(200, body, mimetypes.guess_type(full)[0] or 'application/octet-stream')

    # ----------------------------------------------------------------------- WebSocket
    async def _client(self, ws):
        cid = next(self._ids)
        with self.state.lock:
            role = self.state.arbiter.join(cid)
            hello = {'type': 'hello', 'client': cid, 'role': role, 'factors': display_factors(),
                     'window_s': self.state.samples.window_s, 'period_s': self.period,
                     'models': shipped_models(),
                     'data': self.state.samples.since(0), 'status': self.state.status()}
        self.connections[cid] = ws
        try:
            await ws.send(json.dumps(hello))
            if self._prediction:
                await ws.send(self._prediction)
            async for text in ws:
                await self._request(cid, ws, text)
        except ConnectionClosed:
            pass
        finally:
            self.connections.pop(cid, None)
            with self.state.lock:
                self.state.arbiter.leave(cid)

    async def _request(self, cid, ws, text):
        rid, msg = None, None
        try:
            msg = json.loads(text)
            rid = msg.get('id') if isinstance(msg, dict) else None
            with self.state.lock:
                may = self.state.arbiter.may_command(cid)
            op, args = check_request(msg, may)
            if op in ('take', 'release'):
                with self.state.lock:
                    ok, message = getattr(self.state.arbiter, op)(cid)
            else:
                ok, message = await self.act(cid, op, args)
        except (CommandError, json.JSONDecodeError) as err:
            op, ok, message = msg.get('op') if isinstance(msg, dict) else None, False, str(err)
        except Exception as err:       # a failure in the graph must not close the page
            op, ok, message = msg.get('op'), False, f'{type(err).__name__}: {err}'
        self._answered = True           # the next update carries the status the request changed
        await ws.send(json.dumps({'type': 'result', 'id': rid, 'op': op, 'ok': bool(ok),
                                  'message': message}))

    def submit(self, coro):
        """Run a coroutine on the web loop (from any thread)."""
        return asyncio.run_coroutine_threadsafe(coro, self._loop)

    def publish_prediction(self, pred):
        """Send a new model overlay to every page (called from any thread)."""
        text = json.dumps(dict(pred, type='prediction'))
        self._prediction = text
        if self._loop is not None:
            self._loop.call_soon_threadsafe(lambda: broadcast(list(self.connections.values()), text))

    async def _tick(self):
        """New samples and the status to every page, every ``period`` s."""
        next_t, ticks = time.monotonic(), 0
        while True:
            next_t += self.period
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            if not self.connections:
                with self.state.lock:
                    self._seq = self.state.samples.seq
                continue
            ticks += 1
            with self.state.lock:
                data = self.state.samples.since(self._seq)
                if data['seq']:
                    self._seq = data['seq'][-1]
                # the status (graph, gains, diagnostics) changes slowly: every 4th update
                status = self.state.status() if ticks % 4 == 0 or self._answered else None
                self._answered = False
            msg = {'type': 'data', 'data': data}
            if status is not None:
                msg['status'] = status
            text = json.dumps(msg)
            broadcast(list(self.connections.values()), text)


__all__ = ['WebServer']
