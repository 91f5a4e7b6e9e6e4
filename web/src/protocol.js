// The craneassist WebSocket client shared by the cab display and the dashboard
// (protocol/README.md): hello, heartbeat timer, reconnect with backoff, command ids and
// their acks, message dispatch, a status-age watchdog and the binary edf_slice frame.

export const PROTOCOL_VERSION = 1;

// Stop reasons in the operator's words, for codes whose status carries no text yet
// (the server's `stop_reason.text` always wins when present).
export const STOP_WORDS = {
  operator_stop: 'Stopped by the operator',
  blocked_by_obstacle: 'Blocked by an obstacle: no collision-free way forward',
  goal_unreachable: 'The crane cannot reach this goal',
  no_collision_free_path: 'No collision-free path to the goal',
  operator_link_lost: 'Link to the operator lost',
  joystick_lost: 'Joystick lost',
  map_stale: 'The obstacle map is out of date',
  joint_feedback_stale: 'No joint sensor readings',
  solver_failure: 'The controller failed',
  joint_limit: 'A joint reached its limit',
  emergency_stop: 'Emergency stop',
  service_shutdown: 'The service is shutting down',
  enable_released: 'The enable button was released',
  unobserved_space: 'Only unobserved space leads on: no sensor has seen it',
  lidar_stale: 'A LiDAR stopped sending',
  joint_feedback_invalid: 'A joint sensor reads something impossible',
  planner_failure: 'The path planner failed',
};

export const REFUSAL_WORDS = {
  forbidden: 'A viewer cannot command the crane',
  authority_held: 'Another operator holds command authority',
  no_authority: 'This display does not hold command authority',
  rate_limited: 'Too many commands, slow down',
  goal_unreachable: 'The crane cannot reach this goal',
  map_stale: 'The obstacle map is not ready',
  not_simulated: 'Only on the simulated crane',
  mode_unavailable: 'This mode is not offered now',
  unknown_object: 'No such object in the scene',
  object_exists: 'An object with this name exists',
  nothing_to_resume: 'Nothing to resume',
  wrong_mode: 'Goals are for auto mode: switch to Auto goal first',
  shutting_down: 'The server is shutting down',
  bad_message: 'The server refused the message',
  timeout: 'No answer from the server',
  not_connected: 'Not connected',
};

export function stopReasonText(sr) {
  if (!sr) return '';
  return sr.text || STOP_WORDS[sr.code] || sr.code;
}

// Decodes one binary edf_slice frame (the README's byte table); throws Error saying why.
export function decodeEdfSlice(buffer) {
  const bytes = buffer instanceof ArrayBuffer ? new Uint8Array(buffer) : new Uint8Array(buffer.buffer, buffer.byteOffset, buffer.byteLength);
  if (bytes.length < 8) throw new Error('edf_slice: shorter than its preamble');
  if (bytes[0] !== 0x43 || bytes[1] !== 0x45 || bytes[2] !== 0x44 || bytes[3] !== 0x46) throw new Error('edf_slice: wrong magic');
  const v = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const version = v.getUint16(4, true);
  if (version !== PROTOCOL_VERSION) throw new Error(`edf_slice: protocol version ${version}, expected ${PROTOCOL_VERSION}`);
  const headerLength = v.getUint16(6, true);
  if (headerLength < 52) throw new Error(`edf_slice: header length ${headerLength} below 52`);
  if (bytes.length < headerLength) throw new Error('edf_slice: shorter than its header');
  const nx = v.getUint32(44, true), ny = v.getUint32(48, true);
  // Layers (header of 56 bytes or more): bit 0, an unobserved plane follows the cells.
  const layers = headerLength >= 56 ? v.getUint32(52, true) : 0;
  const planes = (layers & 1) ? 2 : 1;
  const carried = bytes.length - headerLength;
  if (BigInt(nx) * BigInt(ny) * BigInt(planes) !== BigInt(carried)) throw new Error(`edf_slice: ${carried} bytes of cells, expected ${planes}·${nx}·${ny}`);
  const n = nx * ny;
  return {
    version: Number(v.getBigUint64(8, true)),
    stamp: v.getFloat64(16, true),
    z: v.getFloat32(24, true),
    x0: v.getFloat32(28, true),
    y0: v.getFloat32(32, true),
    resolution: v.getFloat32(36, true),
    maxDistance: v.getFloat32(40, true),
    nx, ny,
    cells: bytes.subarray(headerLength, headerLength + n),
    // 1 where the cell is unobserved (no sensor saw it, the crane did not sweep it); null
    // when the server's map does not track what has been seen.
    unobserved: planes === 2 ? bytes.subarray(headerLength + n, headerLength + 2 * n) : null,
  };
}

// Connection states: 'connecting', 'connected' (welcome received, status fresh),
// 'lost' (socket closed or no status for statusTimeoutMs), 'refused' (bad token).
export class Connection {
  constructor({ url, role, token, client, subscribe, statusTimeoutMs = 500, idPrefix, onMessage, onBinary, onState }) {
    this.url = url || defaultUrl();
    this.role = role;
    this.token = token;
    this.client = client || role;
    this.subscribeStreams = subscribe || null;
    this.statusTimeoutMs = statusTimeoutMs;
    this.onMessage = onMessage || (() => {});
    this.onBinary = onBinary || (() => {});
    this.onState = onState || (() => {});
    this.ws = null;
    this.welcome = null;
    this.state = 'connecting';
    this.reason = '';
    this.lastStatusAt = 0;
    this.backoffMs = 250;
    this.pending = new Map();
    this.counter = 0;
    this.idPrefix = idPrefix || `${role[0]}${Math.random().toString(36).slice(2, 7)}`;
    this.stopped = false;
    this.heartbeatTimer = null;
    this.watchdogTimer = setInterval(() => this.watchdog(), 50);
    this.open();
  }

  setState(state, reason = '') {
    if (this.state === state && this.reason === reason) return;
    this.state = state;
    this.reason = reason;
    this.onState(state, reason);
  }

  open() {
    if (this.stopped) return;
    this.setState(this.state === 'refused' ? 'refused' : (this.welcome ? 'lost' : 'connecting'), this.reason);
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (e) {
      this.scheduleReconnect();
      return;
    }
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => {
      ws.send(JSON.stringify({ type: 'hello', role: this.role, token: this.token, client: this.client, protocol: PROTOCOL_VERSION }));
    };
    ws.onmessage = (ev) => {
      if (ws !== this.ws) return;
      if (typeof ev.data !== 'string') {
        try { this.onBinary(decodeEdfSlice(ev.data)); } catch (e) { console.warn(e.message); }
        return;
      }
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      this.dispatch(msg);
    };
    ws.onclose = (ev) => {
      if (ws !== this.ws) return;
      this.ws = null;
      this.stopHeartbeat();
      this.failPending('not_connected');
      if (this.state !== 'refused') this.setState('lost', ev.reason || `connection closed (${ev.code})`);
      this.scheduleReconnect();
    };
    ws.onerror = () => {
      if (ws !== this.ws) return;
      if (this.state === 'connected') this.setState('lost', 'connection error');
    };
  }

  dispatch(msg) {
    switch (msg.type) {
      case 'welcome':
        this.welcome = msg;
        this.backoffMs = 250;
        this.lastStatusAt = performance.now();
        this.setState('connected');
        if (this.role === 'operator') this.startHeartbeat(msg.heartbeat_period);
        if (this.subscribeStreams) this.send({ type: 'subscribe', streams: this.subscribeStreams });
        break;
      case 'status':
        this.lastStatusAt = performance.now();
        if (this.state === 'lost' && this.ws && this.welcome) this.setState('connected');
        break;
      case 'ack': {
        const p = this.pending.get(msg.id);
        if (p) { this.pending.delete(msg.id); clearTimeout(p.timer); p.resolve(msg); }
        break;
      }
      case 'error':
        if (msg.code === 'bad_token' || msg.code === 'unsupported_protocol') this.setState('refused', msg.message || msg.code);
        break;
    }
    this.onMessage(msg);
  }

  watchdog() {
    if (this.state === 'connected' && performance.now() - this.lastStatusAt > this.statusTimeoutMs) {
      this.setState('lost', `no status for ${(this.statusTimeoutMs / 1000).toFixed(1)} s`);
    }
  }

  startHeartbeat(periodS) {
    this.stopHeartbeat();
    // Twice per period, and never slower than every 0.1 s: a late timer still lands in time.
    const ms = Math.min(100, Math.max(20, ((periodS || 0.2) * 1000) / 2));
    this.heartbeatStats = { sent: 0, maxGapMs: 0, gapsOver200: 0, last: 0 };
    const beat = () => {
      if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return;
      this.ws.send('{"type":"heartbeat"}');
      const now = performance.now(), st = this.heartbeatStats;
      if (st.last) {
        const gap = now - st.last;
        st.maxGapMs = Math.max(st.maxGapMs, gap);
        if (gap > 200) st.gapsOver200 += 1;
      }
      st.last = now;
      st.sent += 1;
    };
    beat();
    this.heartbeatTimer = setInterval(beat, ms);
  }

  stopHeartbeat() {
    if (this.heartbeatTimer) clearInterval(this.heartbeatTimer);
    this.heartbeatTimer = null;
  }

  scheduleReconnect() {
    if (this.stopped || this.state === 'refused') return;
    const delay = this.backoffMs;
    this.backoffMs = Math.min(5000, this.backoffMs * 2);
    setTimeout(() => this.open(), delay);
  }

  nextId(kind) {
    this.counter += 1;
    return `${kind}-${this.idPrefix}-${this.counter}`;
  }

  // Sends a message; a command (anything but heartbeat/hello) gets an id if it has none
  // and the returned promise resolves with its ack (or a synthetic failed ack).
  send(obj, timeoutMs = 5000) {
    const msg = { ...obj };
    const needsId = msg.type !== 'heartbeat' && msg.type !== 'hello' && msg.type !== 'joystick';
    if (needsId && !msg.id) msg.id = this.nextId(msg.type || 'cmd');
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) {
      return Promise.resolve({ type: 'ack', id: msg.id, ok: false, error: { code: 'not_connected', message: 'not connected' }, local: true });
    }
    this.ws.send(JSON.stringify(msg));
    if (!needsId) return Promise.resolve(null);
    return new Promise((resolve) => {
      const timer = setTimeout(() => {
        this.pending.delete(msg.id);
        resolve({ type: 'ack', id: msg.id, ok: false, error: { code: 'timeout', message: 'no answer within 5 s' }, local: true });
      }, timeoutMs);
      this.pending.set(msg.id, { resolve, timer });
    });
  }

  // A stream message (no id, no ack: the joystick) sent at once when it changes and
  // repeated every periodMs for as long as the caller refreshes it, at most holdMs after
  // its last refresh; null stops it. In the Worker this keeps the stream steady through
  // short stalls of a page busy drawing, and still ends it when the page stays frozen.
  stream(obj, periodMs = 50, holdMs = 1000) {
    if (!obj) {
      clearInterval(this.streamTimer);
      this.streamTimer = null;
      this.streamed = null;
      return;
    }
    const changed = !this.streamed || JSON.stringify(this.streamed.obj) !== JSON.stringify(obj);
    this.streamed = { obj, until: performance.now() + holdMs };
    if (changed) this.send(obj);
    if (!this.streamTimer) {
      this.streamTimer = setInterval(() => {
        if (!this.streamed || performance.now() > this.streamed.until) {
          this.stream(null);
          return;
        }
        this.send(this.streamed.obj);
      }, periodMs);
    }
  }

  failPending(code) {
    for (const [id, p] of this.pending) {
      clearTimeout(p.timer);
      p.resolve({ type: 'ack', id, ok: false, error: { code, message: code.replace(/_/g, ' ') }, local: true });
    }
    this.pending.clear();
  }

  close() {
    this.stopped = true;
    this.stream(null);
    this.stopHeartbeat();
    clearInterval(this.watchdogTimer);
    if (this.ws) this.ws.close();
  }
}

export function defaultUrl() {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${proto}//${location.host}/ws`;
}

// The same interface as Connection, with the socket, the heartbeat timer and the status
// watchdog in a dedicated Worker: a page busy drawing (a software-rendered 3D view on a
// slow tablet) cannot delay the heartbeats into an operator_link_lost stop.
export class WorkerConnection {
  constructor(opts) {
    this.role = opts.role;
    this.idPrefix = `${opts.role[0]}${Math.random().toString(36).slice(2, 7)}`;
    this.onMessage = opts.onMessage || (() => {});
    this.onBinary = opts.onBinary || (() => {});
    this.onState = opts.onState || (() => {});
    this.state = 'connecting';
    this.welcome = null;
    this.heartbeatStats = null;
    this.pending = new Map();
    this.req = 0;
    this.worker = new Worker(new URL('./connection.worker.js', import.meta.url), { type: 'module' });
    this.worker.onmessage = (e) => {
      const d = e.data;
      if (d.ev === 'state') { this.state = d.state; this.onState(d.state, d.reason); }
      else if (d.ev === 'message') { if (d.msg.type === 'welcome') this.welcome = d.msg; this.onMessage(d.msg); }
      else if (d.ev === 'binary') this.onBinary(d.slice);
      else if (d.ev === 'ack') { const r = this.pending.get(d.req); if (r) { this.pending.delete(d.req); r(d.ack); } }
      else if (d.ev === 'stats') this.heartbeatStats = d.heartbeat;
    };
    this.worker.postMessage({
      op: 'open',
      opts: { url: opts.url || defaultUrl(), role: opts.role, token: opts.token, client: opts.client, subscribe: opts.subscribe || null, statusTimeoutMs: opts.statusTimeoutMs || 500, idPrefix: this.idPrefix },
    });
  }

  send(obj) {
    this.req += 1;
    const req = this.req;
    return new Promise((resolve) => {
      this.pending.set(req, resolve);
      this.worker.postMessage({ op: 'send', req, obj });
    });
  }

  stream(obj, periodMs = 50, holdMs = 1000) { this.worker.postMessage({ op: 'stream', obj, periodMs, holdMs }); }

  close() { this.worker.postMessage({ op: 'close' }); }
}

export function makeConnection(opts) {
  if (typeof Worker !== 'undefined' && new URLSearchParams(location.search).get('worker') !== '0') {
    try { return new WorkerConnection(opts); } catch (e) { console.warn('no worker connection:', e.message); }
  }
  return new Connection(opts);
}

// The token is kept in this tab's sessionStorage: asked once, gone when the tab closes. It
// is never read from the address (a URL ends up in the history, in bookmarks and in proxy
// logs): a ?token= left there is taken out of the address and not used, and a copy an older
// version kept in localStorage is deleted.
export function findToken(key) {
  dropTokenFromAddress();
  try { localStorage.removeItem(key); } catch { /* private mode */ }
  try { return sessionStorage.getItem(key); } catch { return null; }
}

export function storeToken(key, token) {
  try { sessionStorage.setItem(key, token); } catch { /* private mode: asked again on reload */ }
}

export function forgetToken(key) {
  try { sessionStorage.removeItem(key); } catch { /* none */ }
}

function dropTokenFromAddress() {
  const url = new URL(location.href);
  if (!url.searchParams.has('token')) return;
  url.searchParams.delete('token');
  history.replaceState(history.state, '', url.pathname + url.search + url.hash);
}

export function fmt(x, digits = 2) {
  return x === null || x === undefined || !Number.isFinite(x) ? '–' : x.toFixed(digits);
}
