// pend console: one WebSocket to the console node; plots drawn on <canvas>; no build step.
// Values arrive in SI (m, rad) and % PWM; the page shows cart positions in the chosen unit with the
// factor the node sends (computed by pend_plant.units), never a constant of its own.
'use strict';
(function () {
  const $ = (id) => document.getElementById(id);
  const P = window.__pend = {
    client: null, role: null, status: null, factors: { '%': 1, 'm': 1 }, window: 30,
    buf: { seq: [], t: [], x: [], th: [], u: [] }, pred: null, results: [],
    latency: [], drawn: 0, lastDrawnSeq: 0,
  };
  let ws = null, nextId = 1, dirty = true, builtGains = '';
  const pending = new Map();
  const unit = () => $('unit').value;
  const fix = (v, d) => (Math.abs(v) < 0.5 * Math.pow(10, -d) ? 0 : v).toFixed(d);   // no "-0.0"
  const fmtX = (m) => (m == null ? '–' : fix(m * P.factors[unit()], unit() === 'm' ? 3 : 1) + ' ' + unit());

  // ------------------------------------------------------------------------- connection
  function connect() {
    ws = new WebSocket(`ws://${location.host}/ws`);
    ws.onopen = () => { $('conn').textContent = 'live'; $('conn').className = 'pill on'; };
    ws.onclose = () => {
      $('conn').textContent = 'disconnected'; $('conn').className = 'pill off';
      for (const [, r] of pending) r({ ok: false, message: 'connection lost' });
      pending.clear(); setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.type === 'hello') {
        P.client = m.client; P.factors = m.factors; P.window = m.window_s;
        P.buf = { seq: [], t: [], x: [], th: [], u: [] };
        $('models').innerHTML = '';
        for (const name of m.models) $('models').append(new Option(name, name));
        append(m.data); status(m.status);
      } else if (m.type === 'data') { append(m.data); if (m.status) status(m.status); }
      else if (m.type === 'prediction') { P.pred = m; dirty = true; }
      else if (m.type === 'result') {
        P.results.push(m);
        log((m.ok ? '✓ ' : '✗ ') + m.op + ': ' + m.message, m.ok);
        const r = pending.get(m.id); if (r) { pending.delete(m.id); r(m); }
      }
    };
  }
  function send(op, fields) {
    const id = nextId++;
    return new Promise((resolve) => {
      if (!ws || ws.readyState !== 1) { resolve({ ok: false, message: 'not connected' }); return; }
      pending.set(id, resolve);
      ws.send(JSON.stringify(Object.assign({ op, id }, fields || {})));
    });
  }
  P.send = send;

  function append(d) {
    const b = P.buf, last = b.seq.length ? b.seq[b.seq.length - 1] : 0;
    for (let i = 0; i < d.seq.length; i++) {
      if (d.seq[i] <= last) continue;
      b.seq.push(d.seq[i]); b.t.push(d.t[i]); b.x.push(d.x[i]); b.th.push(d.th[i]); b.u.push(d.u[i]);
    }
    if (b.t.length) {
      const tmin = b.t[b.t.length - 1] - P.window;
      let k = 0; while (k < b.t.length && b.t[k] < tmin) k++;
      if (k > 0) for (const key of Object.keys(b)) b[key].splice(0, k);
    }
    if (d.seq.length) dirty = true;
  }

  function log(text, ok) {
    const li = document.createElement('li');
    li.textContent = new Date().toLocaleTimeString() + '  ' + text;
    li.className = ok ? 'ok' : 'bad';
    $('log').prepend(li);
    while ($('log').children.length > 30) $('log').lastChild.remove();
  }

  // ------------------------------------------------------------------------- status
  function status(s) {
    P.status = s;
    const commander = s.commander === P.client;
    P.role = commander ? 'command' : 'read-only';
    $('role').textContent = commander ? 'you command' : (s.commander ? `read-only (browser ${s.commander} commands)` : 'read-only (command free)');
    $('role').className = 'pill ' + (commander ? 'cmdr' : 'ro');
    $('readonly-note').hidden = commander;
    $('take').hidden = commander || s.commander !== null;
    $('release').hidden = !commander;
    $('clients').textContent = `${s.clients} browser${s.clients === 1 ? '' : 's'}`;
    for (const el of document.querySelectorAll('.cmd')) el.disabled = !commander;
    const plant = s.graph.plant;
    $('plant').textContent = 'plant: ' + (plant || 'none found');
    document.body.classList.toggle('bridge', plant === 'serial_bridge');
    $('plant-reset').hidden = plant !== 'plant_sim';
    // controller selector
    const sel = $('controller'), names = s.graph.controllers.join(',');
    if (sel.dataset.names !== names) {
      sel.dataset.names = names; sel.innerHTML = '';
      for (const c of s.graph.controllers) sel.add(new Option(c, c));
      if (!s.graph.controllers.length) sel.add(new Option('no controller running', ''));
    }
    if (s.controller) sel.value = s.controller;
    // safety
    const st = s.safety;
    $('safety-state').textContent = st.state; $('safety-state').className = 'badge ' + st.state;
    $('safety-reason').textContent = st.reason;
    $('safety-card').classList.toggle('tripped', !!st.tripped);
    $('errors').innerHTML = '';
    for (const e of st.errors) { const li = document.createElement('li'); li.textContent = e; $('errors').append(li); }
    $('d-ctrl').textContent = s.controller || 'no controller';
    $('d-cstate').textContent = st.state;
    $('d-plant').textContent = plant || 'plant';
    $('sp-now').textContent = s.setpoint == null ? '' : 'now ' + fmtX(s.setpoint);
    $('d-r').textContent = s.setpoint == null ? '–' : fmtX(s.setpoint);
    gains(s);
    // identifier
    const id = s.identifier;
    $('id-node').textContent = s.graph.identifier || '(no identifier running)';
    $('id-msg').textContent = id.message || '';
    $('bag').textContent = id.bag || '–';
    $('report').hidden = !id.report;
    // overlay
    const ov = s.overlay, f = ov.fit_pct;
    $('fit-x').textContent = f && f.x != null ? f.x.toFixed(1) + ' %' : '–';
    $('fit-th').textContent = f && f.theta != null ? f.theta.toFixed(1) + ' %' : '–';
    $('overlay-msg').textContent = (ov.model ? ov.model + ': ' : '') + ov.message;
    if (!ov.model && P.pred) { P.pred = null; dirty = true; }
    if (s.bridge && s.bridge.fan_pct != null && document.activeElement !== $('fan')) {
      $('fan').value = s.bridge.fan_pct; $('fan-val').textContent = s.bridge.fan_pct + ' %';
    }
    if (s.bridge && s.bridge.gains && document.activeElement !== $('onboard-gains')) $('onboard-gains').value = s.bridge.gains.join(' ');
  }

  function gains(s) {
    const params = s.params.filter((p) => p.type === 'double' && !p.read_only);
    const key = s.controller + ':' + params.map((p) => p.name).join(',');
    const body = $('gains').tBodies[0];
    $('gains-node').textContent = s.controller ? `(${s.controller}, live ROS parameters)` : '';
    if (key !== builtGains) {
      builtGains = key; body.innerHTML = '';
      for (const p of params) {
        const tr = body.insertRow();
        tr.title = p.description;
        tr.insertCell().outerHTML = `<td class="name">${p.name}</td>`;
        const inp = document.createElement('input');
        inp.dataset.param = p.name; inp.className = 'cmd';
        inp.addEventListener('change', () => setParam(s.controller, p.name, inp));
        inp.addEventListener('keydown', (e) => { if (e.key === 'Enter') inp.blur(); });
        tr.insertCell().append(inp);
        const r = tr.insertCell(); r.className = 'range';
        r.textContent = p.lo != null ? `[${+p.lo.toPrecision(4)}, ${+p.hi.toPrecision(4)}]` : '';
        const mr = body.insertRow(); mr.className = 'msgrow'; mr.hidden = true;
        const m = mr.insertCell(); m.colSpan = 3; m.className = 'msg'; m.dataset.paramMsg = p.name;
      }
    }
    for (const p of params) {
      const inp = body.querySelector(`input[data-param="${p.name}"]`);
      if (inp && document.activeElement !== inp && !inp.dataset.editing) inp.value = +Number(p.value).toPrecision(6);
      if (inp) inp.disabled = P.role !== 'command';
    }
  }

  async function setParam(node, name, inp) {
    inp.dataset.editing = '1';
    const cell = document.querySelector(`[data-param-msg="${name}"]`);
    cell.textContent = '…'; cell.className = 'msg'; cell.parentElement.hidden = false;
    const r = await send('param', { node, name, value: inp.value });
    cell.textContent = r.ok ? `${name} applied` : `refused by ${node}: ${r.message}`;
    cell.className = 'msg ' + (r.ok ? 'ok' : 'bad');
    inp.classList.toggle('refused', !r.ok);
    delete inp.dataset.editing;
  }

  // ------------------------------------------------------------------------- controls
  const on = (id, fn) => $(id).addEventListener('click', fn);
  on('take', () => send('take')); on('release', () => send('release'));
  on('enable', () => send('enable', { on: true })); on('disable', () => send('enable', { on: false }));
  on('reset', () => send('reset')); on('plant-reset', () => send('plant_reset'));
  on('setpoint-go', () => send('setpoint', { value: $('setpoint').value, unit: unit() }));
  $('setpoint').addEventListener('keydown', (e) => { if (e.key === 'Enter') $('setpoint-go').click(); });
  on('goto-go', () => send('goto', { value: $('goto').value, unit: unit() }));
  $('controller').addEventListener('change', () => send('select_controller', { node: $('controller').value }));
  $('unit').addEventListener('change', () => {
    const old = unit() === 'm' ? '%' : 'm', k = P.factors[unit()] / P.factors[old];
    for (const id of ['setpoint', 'goto']) { const v = parseFloat($(id).value); if (isFinite(v)) $(id).value = +(v * k).toPrecision(4); }
    $('x-unit').textContent = unit() === 'm' ? '(m)' : '(% of rail)'; dirty = true;
    if (P.status) status(P.status);
  });
  on('reference', () => send('reference')); on('arm', () => send('arm', { on: true })); on('disarm', () => send('arm', { on: false }));
  on('onboard-on', () => send('onboard', { on: true })); on('onboard-off', () => send('onboard', { on: false }));
  on('onboard-set', () => send('onboard_gains', { gains: $('onboard-gains').value.trim().split(/[\s,]+/) }));
  $('fan').addEventListener('input', () => { $('fan-val').textContent = $('fan').value + ' %'; });
  $('fan').addEventListener('change', () => send('fan', { pct: $('fan').value }));
  on('id-start', () => send('id_start')); on('id-stop', () => send('id_stop')); on('id-diagnose', () => send('id_diagnose'));
  on('model-set', () => send('model', { name: $('model').value }));
  $('x-unit').textContent = '(% of rail)';

  // ------------------------------------------------------------------------- plots
  function plot(canvas, series, opts) {
    const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== w * dpr || canvas.height !== h * dpr) { canvas.width = w * dpr; canvas.height = h * dpr; }
    const g = canvas.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0); g.clearRect(0, 0, w, h);
    const L = 52, R = 10, T = 8, B = 22, pw = w - L - R, ph = h - T - B;
    const t1 = opts.t1, t0 = t1 - P.window;
    let lo = Infinity, hi = -Infinity;
    for (const s of series) for (let i = 0; i < s.y.length; i++) {
      const v = s.y[i]; if (v == null || s.t[i] < t0) continue; if (v < lo) lo = v; if (v > hi) hi = v;
    }
    if (opts.range) { lo = Math.min(lo, opts.range[0]); hi = Math.max(hi, opts.range[1]); }
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < (opts.minSpan || 0)) { const c = (hi + lo) / 2; lo = c - opts.minSpan / 2; hi = c + opts.minSpan / 2; }
    const pad = (hi - lo) * 0.08 || Math.abs(hi) * 0.1 || 1; lo -= pad; hi += pad;
    const X = (t) => L + (t - t0) / P.window * pw, Y = (v) => T + (hi - v) / (hi - lo) * ph;
    g.font = '11px system-ui, sans-serif'; g.fillStyle = '#6b7585'; g.strokeStyle = '#e5e9f0'; g.lineWidth = 1;
    const step = niceStep((hi - lo) / 5), dec = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    for (let k = Math.ceil(lo / step); k * step <= hi; k++) {
      const v = k * step, y = Y(v); g.beginPath(); g.moveTo(L, y); g.lineTo(L + pw, y); g.stroke();
      g.fillText(fix(v, dec), 4, y + 4);
    }
    for (let s = 0; s <= P.window; s += 5) {
      const x = X(t1 - s); g.beginPath(); g.moveTo(x, T); g.lineTo(x, T + ph); g.stroke();
      g.fillText(s === 0 ? 'now' : `−${s} s`, x - 12, h - 6);
    }
    g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
    for (const s of series) {
      g.strokeStyle = s.color; g.lineWidth = s.width || 1.5; g.setLineDash(s.dash || []);
      g.beginPath(); let pen = false;
      for (let i = 0; i < s.y.length; i++) {
        const v = s.y[i];
        if (v == null || s.t[i] == null || s.t[i] < t0 - 1) { pen = false; continue; }
        const x = X(s.t[i]), y = Y(v);
        if (pen) g.lineTo(x, y); else { g.moveTo(x, y); pen = true; }
      }
      g.stroke();
    }
    g.restore(); g.setLineDash([]);
    g.strokeStyle = '#c6cdd8'; g.strokeRect(L, T, pw, ph);
  }
  function niceStep(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(raw || 1))), f = raw / p;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
  }

  function draw() {
    requestAnimationFrame(draw);
    if (!dirty) return;
    dirty = false;
    const b = P.buf, n = b.t.length;
    if (!n) return;
    const t1 = b.t[n - 1], k = P.factors[unit()];
    const xs = b.x.map((v) => v * k);
    const sx = [{ t: b.t, y: xs, color: '#1d4ed8' }], sth = [{ t: b.t, y: b.th, color: '#1d4ed8' }];
    const st = P.status;
    if (st && st.setpoint != null) sx.unshift({ t: [t1 - P.window, t1], y: [st.setpoint * k, st.setpoint * k], color: '#9ca3af', dash: [6, 4] });
    if (P.pred) {
      sx.push({ t: P.pred.t, y: P.pred.x.map((v) => (v == null ? null : v * k)), color: '#ea580c', width: 2 });
      sth.push({ t: P.pred.t, y: P.pred.th, color: '#ea580c', width: 2 });
    }
    plot($('cx'), sx, { t1, minSpan: 0.01 * k });        // at least 1 cm tall
    plot($('cth'), sth, { t1, minSpan: 0.01 });
    plot($('cu'), [{ t: b.t, y: b.u, color: '#0f766e' }], { t1, range: [-5, 5] });
    $('u-now').textContent = fix(b.u[n - 1], 1) + ' %';
    $('x-now').textContent = fmtX(b.x[n - 1]);
    $('th-now').textContent = fix(b.th[n - 1], 3) + ' rad';
    $('d-u').textContent = 'u ' + fix(b.u[n - 1], 1) + ' %';
    $('d-x').textContent = 'x ' + fmtX(b.x[n - 1]);
    $('d-th').textContent = 'θ ' + fix(b.th[n - 1], 3);
    // the newest sample is on screen now: its age (ms) from its stamp (bench/console.py reads it)
    const seq = b.seq[n - 1];
    if (seq !== P.lastDrawnSeq) {
      P.lastDrawnSeq = seq; P.drawn++;
      P.latency.push(performance.timeOrigin + performance.now() - t1 * 1000);
      if (P.latency.length > 20000) P.latency.splice(0, 10000);
    }
  }

  connect();
  requestAnimationFrame(draw);
})();
