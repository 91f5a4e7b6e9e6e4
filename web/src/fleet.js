// The fleet page (/fleet): every crane that reports to the fleet's MQTT broker, read over
// the broker's WebSocket listener with mqtt.js (the topics and payloads of the fleet
// contract: craneassist/<id>/online, /status, /events, /health). Read-only: a row opens
// that crane's own dashboard.
import './style.css';
import './fleet.css';
import mqtt from 'mqtt';
import { initTheme } from './common.js';
import { stopReasonText } from './protocol.js';

const $ = (id) => document.getElementById(id);
const CRED_KEY = 'craneassist.fleetCredentials';  // sessionStorage: gone with the tab
const CLIENT_KEY = 'craneassist.fleetClientId';   // localStorage: the persistent session's id
const DEFAULT_PERIOD_S = 1;   // status period assumed until two statuses arrived
const STALE_PERIODS = 3;      // silent for this many status periods: shown offline
const STALE_MIN_S = 3;
const EVENTS_KEPT = 50;

initTheme($('theme'));

// --- where and who: broker URL, client id, credentials -------------------------------
function brokerUrl() {
  const q = new URLSearchParams(location.search).get('broker');
  if (q) {
    try {
      const u = new URL(q);
      if (u.protocol === 'ws:' || u.protocol === 'wss:') return u.href;
    } catch { /* not a URL: the default */ }
  }
  return `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.hostname || '127.0.0.1'}:9001`;
}

function clientId() {
  let id = null;
  try { id = localStorage.getItem(CLIENT_KEY); } catch { /* none */ }
  if (!id || !/^[A-Za-z0-9_-]{1,23}$/.test(id)) {
    const r = new Uint8Array(6);
    crypto.getRandomValues(r);
    id = 'fleet-' + Array.from(r, (b) => b.toString(16).padStart(2, '0')).join('');
    try { localStorage.setItem(CLIENT_KEY, id); } catch { /* this tab only */ }
  }
  return id;
}

// The shared id is this browser's persistent session. A second tab open at the same time
// would take that session over (the broker closes the older connection, which reconnects,
// and so on): the tab that holds the Web Lock has it, another gets a session of its own.
function sessionClientId() {
  const shared = clientId();
  if (!navigator.locks) return Promise.resolve(shared);  // not a secure context: one tab, please
  return new Promise((resolve) => {
    navigator.locks.request('craneassist.fleetSession', { ifAvailable: true }, (lock) => {
      if (lock) { resolve(shared); return new Promise(() => {}); }  // held while the tab lives
      let id = null;
      try { id = sessionStorage.getItem(CLIENT_KEY); } catch { /* none */ }
      if (!id) {
        id = `${shared.slice(0, 17)}-t${Math.floor(Math.random() * 1e4)}`;
        try { sessionStorage.setItem(CLIENT_KEY, id); } catch { /* none */ }
      }
      resolve(id);
      return null;
    });
  });
}

// Credentials: from the fragment (tests) or the form, kept in sessionStorage. Never read
// from the query: one there is taken out of the address and not used.
function takeCredentials() {
  const SECRET = /^(user|pass|password|username)=/;
  const kept = location.search.slice(1).split('&').filter((p) => p && !SECRET.test(p));
  let changed = kept.length !== location.search.slice(1).split('&').filter((p) => p).length;
  const frag = new URLSearchParams(location.hash.slice(1));
  if (frag.has('user') && frag.has('pass')) {
    try { sessionStorage.setItem(CRED_KEY, JSON.stringify({ user: frag.get('user'), pass: frag.get('pass') })); } catch { /* none */ }
    changed = true;
  }
  if (changed) history.replaceState(null, '', location.pathname + (kept.length ? `?${kept.join('&')}` : ''));
  try { return JSON.parse(sessionStorage.getItem(CRED_KEY) || 'null'); } catch { return null; }
}
function forgetCredentials() { try { sessionStorage.removeItem(CRED_KEY); } catch { /* none */ } }

function askCredentials(message) {
  const el = $('credPrompt');
  el.style.display = 'flex';
  $('credError').textContent = message || '';
  const form = el.querySelector('form');
  (message ? $('credPass') : ($('credUser').value ? $('credPass') : $('credUser'))).focus();
  return new Promise((resolve) => {
    form.onsubmit = (e) => {
      e.preventDefault();
      const user = $('credUser').value.trim(), pass = $('credPass').value;
      if (!user || !pass) return;
      el.style.display = 'none';
      try { sessionStorage.setItem(CRED_KEY, JSON.stringify({ user, pass })); } catch { /* none */ }
      resolve({ user, pass });
    };
  });
}

// --- the model: one entry per crane ---------------------------------------------------
const cranes = new Map();
const conn = { state: 'connecting', since: Date.now(), connects: 0, sessionPresent: null, error: '', messages: 0, url: brokerUrl(), clientId: null };

function crane(id) {
  let c = cranes.get(id);
  if (!c) {
    c = { id, online: null, reason: '', version: '', dashboard: '', status: null, lastStop: null, lastUtc: null,
      statusUtcs: [], runs: new Map(), run: '', missed: 0, duplicates: 0, eventsReceived: 0, events: [], health: null, row: null };
    cranes.set(id, c);
  }
  return c;
}
const nowS = () => Date.now() / 1000;
function touch(c, utc) { if (Number.isFinite(utc) && (c.lastUtc === null || utc > c.lastUtc)) c.lastUtc = utc; }

// The status period from the spacing of the last statuses (median), for the silence rule.
function periodOf(c) {
  const u = c.statusUtcs;
  if (u.length < 2) return DEFAULT_PERIOD_S;
  const d = u.slice(1).map((t, i) => t - u[i]).filter((x) => x > 0).sort((a, b) => a - b);
  return d.length ? Math.min(60, Math.max(0.1, d[Math.floor(d.length / 2)])) : DEFAULT_PERIOD_S;
}
function staleAfter(c) { return Math.max(STALE_MIN_S, STALE_PERIODS * periodOf(c)); }
function ageOf(c) { return c.lastUtc === null ? null : Math.max(0, nowS() - c.lastUtc); }

// online: the retained online message says so and a message came within staleAfter;
// offline: the online message says offline (its reason), or the crane fell silent.
function linkOf(c) {
  if (c.online === false) return { link: 'offline', why: c.reason || 'offline' };
  const age = ageOf(c);
  if (age === null) return { link: 'unknown', why: 'no message yet' };
  if (age > staleAfter(c)) return { link: 'offline', why: `silent ${Math.round(age)} s` };
  return { link: 'online', why: c.online === true ? '' : 'no online message' };
}

function onMessage(topic, payload, packet) {
  const m = /^craneassist\/([A-Za-z0-9_-]{1,64})\/(online|status|events|health)$/.exec(topic);
  if (!m) return;
  let msg;
  try { msg = JSON.parse(new TextDecoder().decode(payload)); } catch { return; }
  if (!msg || typeof msg !== 'object') return;
  conn.messages += 1;
  const c = crane(m[1]);
  const utc = Number(msg.utc);
  switch (m[2]) {
    case 'online':
      c.online = msg.online === true;
      c.reason = msg.online ? '' : String(msg.reason || 'offline');
      if (msg.online) { c.version = String(msg.version || ''); c.dashboard = safeUrl(msg.dashboard); c.onlineUtc = utc; c.onlineAt = Date.now(); }
      if (msg.online === false && !Number.isFinite(utc) && !packet.retain) touch(c, nowS());  // the last will has no utc
      touch(c, utc);
      break;
    case 'status':
      if (c.status && Number.isFinite(c.status.utc) && utc < c.status.utc) break;  // an older one (a retained copy)
      c.status = msg;
      if (Number.isFinite(utc)) { c.statusUtcs.push(utc); if (c.statusUtcs.length > 6) c.statusUtcs.shift(); }
      if (msg.last_stop && (!c.lastStop || !(c.lastStop.utc > msg.last_stop.utc))) c.lastStop = msg.last_stop;
      // A status after an offline message: the crane is back (its online message follows).
      if (c.online === false && Number.isFinite(utc) && !packet.retain) c.online = null;
      touch(c, utc);
      break;
    case 'events': {
      c.eventsReceived += 1;
      const run = String(msg.run ?? ''), seq = Number(msg.seq);
      if (Number.isInteger(seq)) {
        const last = c.runs.get(run);
        if (last === undefined) c.runs.set(run, seq);
        else if (seq > last) { c.missed += seq - last - 1; c.runs.set(run, seq); }
        else c.duplicates += 1;
        c.run = run;
      }
      c.events.push({ run, seq, kind: msg.kind, code: msg.code || '', text: msg.text || '', utc, receivedAt: Date.now() });
      if (c.events.length > EVENTS_KEPT) c.events.shift();
      if (msg.kind === 'stop' && msg.code && (!c.lastStop || !(c.lastStop.utc > utc))) c.lastStop = { code: msg.code, text: msg.text || '', utc };
      touch(c, utc);
      break;
    }
    case 'health':
      c.health = msg;
      if (!packet.retain) touch(c, Number.isFinite(utc) ? utc : nowS());
      break;
  }
  scheduleRender();
}

function safeUrl(s) {
  try { const u = new URL(String(s)); return u.protocol === 'http:' || u.protocol === 'https:' ? u.href : ''; } catch { return ''; }
}

// --- the table ---------------------------------------------------------------------------
const STATE_WORDS = { idle: 'Idle', planning: 'Planning', moving: 'Moving', stopping: 'Stopping', stopped: 'Stopped', reached: 'Reached', fault: 'Fault' };
const COLS = ['id', 'link', 'state', 'mode', 'stop', 'age', 'missed'];

function openDashboard(c) { if (c.dashboard) window.open(c.dashboard, '_blank', 'noopener'); }

function makeRow(c) {
  const tr = document.createElement('tr');
  tr.tabIndex = 0;
  tr.dataset.crane = c.id;
  const cells = {};
  for (const k of COLS) { const td = document.createElement(k === 'id' ? 'th' : 'td'); if (k === 'id') td.scope = 'row'; td.className = `c-${k}`; tr.appendChild(td); cells[k] = td; }
  const a = document.createElement('a');
  a.target = '_blank'; a.rel = 'noopener';
  a.textContent = c.id;
  cells.id.appendChild(a);
  cells.a = a;
  tr.addEventListener('click', (e) => { if (!e.target.closest('a')) openDashboard(c); });
  tr.addEventListener('keydown', (e) => { if (e.key === 'Enter' && e.target === tr) { e.preventDefault(); openDashboard(c); } });
  c.row = { tr, cells };
  return tr;
}

function fmtAge(s) {
  if (s === null) return '–';
  if (s < 60) return `${Math.floor(s)} s ago`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.floor(s % 60)} s ago`;
  return `${Math.floor(s / 3600)} h ${Math.floor((s % 3600) / 60)} min ago`;
}
function setText(el, t) { if (el.textContent !== t) el.textContent = t; }

function renderRow(c) {
  if (!c.row) makeRow(c);
  const { tr, cells } = c.row;
  const { link, why } = linkOf(c);
  const s = c.status;
  const stale = link !== 'online';
  tr.className = `l-${link}${s ? ` s-${s.state}` : ''}`;
  tr.dataset.link = link;
  tr.dataset.state = s ? s.state : '';
  tr.dataset.mode = s ? s.mode : '';
  tr.setAttribute('aria-label', `${c.id}: ${link}${why ? ` (${why})` : ''}, ${s ? s.state : 'no status'}${c.dashboard ? ', Enter opens its dashboard' : ''}`);
  if (c.dashboard) cells.a.href = c.dashboard; else cells.a.removeAttribute('href');
  setText(cells.link, link === 'online' ? 'online' : link === 'offline' ? `offline${why ? ` (${why})` : ''}` : 'unknown');
  const state = s ? STATE_WORDS[s.state] || s.state : '–';
  setText(cells.state, s && stale ? `${state} (last known)` : state);
  const reason = s && s.stop_reason ? ` — ${stopReasonText(s.stop_reason)}` : '';
  cells.state.title = reason ? reason.slice(3) : '';
  setText(cells.mode, s ? String(s.mode) : '–');
  const ls = c.lastStop;
  setText(cells.stop, ls ? `${stopReasonText(ls)} (${ls.code})${ls.utc ? ` · ${new Date(ls.utc * 1000).toLocaleTimeString([], { hour12: false })}` : ''}` : '–');
  setText(cells.age, fmtAge(ageOf(c)));
  setText(cells.missed, c.duplicates ? `${c.missed} (${c.duplicates} twice)` : String(c.missed));
  cells.missed.classList.toggle('bad', c.missed > 0);
}

let renderPending = false;
function scheduleRender() {
  if (renderPending) return;
  renderPending = true;
  setTimeout(render, 0);
}
function render() {
  renderPending = false;
  const body = $('fleetRows');
  const ids = [...cranes.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
  ids.forEach((id, i) => {
    const c = cranes.get(id);
    renderRow(c);
    if (body.children[i] !== c.row.tr) body.insertBefore(c.row.tr, body.children[i] || null);
  });
  $('empty').hidden = ids.length > 0;
  const links = ids.map((id) => linkOf(cranes.get(id)).link);
  const on = links.filter((l) => l === 'online').length;
  setText($('summary'), ids.length ? `${ids.length} crane${ids.length === 1 ? '' : 's'}: ${on} online, ${ids.length - on} offline` : 'No crane has reported yet');
  renderConn();
}
function renderConn() {
  const el = $('brokerConn'), banner = $('banner');
  const since = new Date(conn.since).toLocaleTimeString([], { hour12: false });
  const secs = Math.round((Date.now() - conn.since) / 1000);
  let t;
  if (conn.state === 'connected') t = 'BROKER CONNECTED';
  else if (conn.state === 'reconnecting') t = `RECONNECTING since ${since} (${secs} s)`;
  else if (conn.state === 'refused') t = `REFUSED: ${conn.error}`;
  else t = 'connecting…';
  setText(el, t);
  banner.className = conn.state === 'connected' ? 's-idle' : 's-lost';
  banner.dataset.broker = conn.state;
}
setInterval(render, 1000);  // ages tick, silence is noticed

$('brokerUrl').textContent = `(broker ${conn.url})`;
$('staleRule').textContent = `Offline: the crane's retained online message says so (its reason), or no message from it for ${STALE_PERIODS} status periods (at least ${STALE_MIN_S} s). Ages use the crane's own clock. Select a row (click or Enter) to open that crane's dashboard.`;

// --- the connection ---------------------------------------------------------------------
let client = null;
function setConn(state, error = '') {
  if (conn.state !== state) { conn.state = state; conn.since = Date.now(); }
  conn.error = error;
  renderConn();
}

async function start() {
  let cred = takeCredentials();
  if (!cred) cred = await askCredentials();
  conn.clientId = await sessionClientId();
  client = mqtt.connect(conn.url, {
    clientId: conn.clientId,
    clean: false,            // a persistent session: the broker queues QoS 1 events while the page is away
    protocolVersion: 4,      // MQTT 3.1.1: the session lasts until the broker's persistent_client_expiration
    username: cred.user,
    password: cred.pass,
    keepalive: 5,
    reconnectPeriod: 500,
    connectTimeout: 3000,
    resubscribe: true,
  });
  client.on('connect', (connack) => {
    conn.connects += 1;
    conn.sessionPresent = !!connack.sessionPresent;
    setConn('connected');
    // The session keeps the subscriptions across reconnects; asked again (idempotent) in
    // case the broker lost it.
    client.subscribe({ 'craneassist/+/online': { qos: 1 }, 'craneassist/+/events': { qos: 1 }, 'craneassist/+/status': { qos: 0 }, 'craneassist/+/health': { qos: 0 } });
  });
  client.on('reconnect', () => { if (conn.state !== 'refused') setConn('reconnecting'); });
  client.on('close', () => { if (conn.state === 'connected') setConn('reconnecting'); });
  client.on('offline', () => { if (conn.state === 'connected') setConn('reconnecting'); });
  client.on('error', (e) => {
    // CONNACK 4 (bad user name or password) / 5 (not authorised): ask again.
    if (e && (e.code === 4 || e.code === 5 || e.code === 134 || e.code === 135)) {
      setConn('refused', e.code === 5 || e.code === 135 ? 'not authorised' : 'bad user or password');
      client.end(true);
      forgetCredentials();
      askCredentials('The broker refused these credentials.').then(() => location.reload());
    }
  });
  client.on('message', onMessage);
}

function snapshot(c) {
  const { link, why } = linkOf(c);
  const s = c.status;
  return {
    id: c.id, link, why, online: c.online, onlineUtc: c.onlineUtc ?? null, onlineAt: c.onlineAt ?? null, reason: c.reason, version: c.version, dashboard: c.dashboard,
    state: s ? s.state : null, mode: s ? s.mode : null, stopReason: s ? s.stop_reason : null, seq: s ? s.seq : null,
    lastStop: c.lastStop, ageS: ageOf(c), staleAfterS: staleAfter(c), missed: c.missed, duplicates: c.duplicates,
    eventsReceived: c.eventsReceived, run: c.run, lastEvent: c.events.length ? c.events[c.events.length - 1] : null,
    health: c.health,
  };
}

// Page state for tests (as the cab's and dashboard's `window.craneassist`).
window.craneassist = Object.freeze({
  get connected() { return conn.state === 'connected'; },
  get connState() { return conn.state; },
  get connSince() { return conn.since; },
  get connects() { return conn.connects; },
  get sessionPresent() { return conn.sessionPresent; },
  get clientId() { return conn.clientId; },
  get brokerUrl() { return conn.url; },
  get messages() { return conn.messages; },
  get cranes() { return [...cranes.values()].map(snapshot).sort((a, b) => a.id.localeCompare(b.id, undefined, { numeric: true })); },
  crane: (id) => (cranes.has(id) ? snapshot(cranes.get(id)) : null),
  events: (id) => (cranes.has(id) ? cranes.get(id).events.slice() : []),
  get bannerText() { return $('banner').textContent.replace(/\s+/g, ' ').trim(); },
});

render();
start();
