// The cab display: operator role, goal selection, STOP, status at a glance, sim controls.
import './style.css';
import { makeConnection, findToken, storeToken, fmt, stopReasonText, REFUSAL_WORDS } from './protocol.js';
import { CraneView } from './view3d.js';
import { initTheme, renderBanner, EventList, promptToken, askAgain } from './common.js';

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = 'craneassist.operatorToken';
const ALL_MODES = ['manual', 'assist', 'tip', 'auto'];
const MODE_WORDS = { manual: 'Manual', assist: 'Assist', tip: 'Tip control', auto: 'Auto goal' };
const LINKS = ['boom', 'arm', 'gripper'];

const app = {
  connState: 'connecting', connReason: '', welcome: null, lastStatus: null, goal: null, sentGoal: null,
  lastAck: null, acks: [], horizon: null, reference: null, map: null, slice: null, obstacles: [], events: [],
  sliceOn: false, sliceZ: 1.0, lastStatusAt: 0, lostAt: null,
};

const theme = initTheme($('theme'));
const view = new CraneView($('view'), { onGroundTap: (p) => placeGoal(p) });
theme.onChange((t) => view.setTheme(t));
const events = new EventList($('events'));

// --- page state for tests and debugging (read-only) ---
window.craneassist = Object.freeze({
  get state() { return app.connState === 'connected' ? (app.lastStatus ? app.lastStatus.state : null) : 'not_connected'; },
  get stopReason() { return app.lastStatus ? app.lastStatus.stop_reason : null; },
  get connected() { return app.connState === 'connected'; },
  get connection() { return app.connState; },
  get lastStatus() { return app.lastStatus; },
  get welcome() { return app.welcome; },
  get goal() { return app.goal ? { ...app.goal } : null; },
  get sentGoal() { return app.sentGoal; },
  get lastAck() { return app.lastAck; },
  get acks() { return app.acks.slice(); },
  get horizon() { return app.horizon; },
  get reference() { return app.reference; },
  get map() { return app.map ? { version: app.map.version, voxels: app.map.voxels.length } : null; },
  get slice() {
    if (!app.slice) return null;
    const s = app.slice;
    let unobserved = null;
    if (s.unobserved) { unobserved = 0; for (let i = 0; i < s.unobserved.length; i++) unobserved += s.unobserved[i]; }
    return { version: s.version, z: s.z, nx: s.nx, ny: s.ny, resolution: s.resolution, maxDistance: s.maxDistance, x0: s.x0, y0: s.y0, unobserved, shown: app.sliceOn };
  },
  get obstacles() { return app.obstacles.map((o) => ({ ...o })); },
  get events() { return events.items.slice(); },
  get bannerText() { return $('banner').textContent.replace(/\s+/g, ' ').trim(); },
  get skeleton() { return view.skeleton || null; },
  get framesRendered() { return view.frames; },
  get glRenderer() { return view.glRenderer; },
  get theme() { return theme.theme; },
  get joystick() { return { axes: joy.axes.slice(), enable: joy.enable, sending: Boolean(joy.timer) }; },
  get heartbeat() { return conn && conn.heartbeatStats ? { ...conn.heartbeatStats } : null; },
  worldToClient: (x, y, z) => view.worldToClient(x, y, z),
});

let conn = null;

async function start() {
  let token = findToken(TOKEN_KEY);
  if (!token) { token = await promptToken($('tokenPrompt')); storeToken(TOKEN_KEY, token); }
  conn = makeConnection({
    role: 'operator', token, client: 'cab display',
    onState: (s, reason) => {
      app.connState = s; app.connReason = reason;
      if (s !== 'connected') app.lostAt = performance.now();
      if (s === 'refused') askAgain(TOKEN_KEY, $('tokenPrompt'));
      events.addLocal('connection', s === 'connected' ? 'connected' : `${s}${reason ? ': ' + reason : ''}`);
      render();
    },
    onMessage: onMessage,
    onBinary: (s) => { app.slice = s; if (app.sliceOn) view.setSlice(s); },
  });
}

function subscribeStreams(w) {
  const offered = new Set(w.streams || []);
  const want = { reference: { rate_hz: 2 }, horizon: { rate_hz: 10 }, map: { rate_hz: 1, radius: Math.min(50, (w.crane.reach || 10) + 5) } };
  if (app.sliceOn) want.edf_slice = { rate_hz: 1, z: app.sliceZ };
  const streams = {};
  for (const [k, v] of Object.entries(want)) if (offered.has(k)) streams[k] = v;
  if (Object.keys(streams).length) command({ type: 'subscribe', streams }, false);
}

function onMessage(m) {
  switch (m.type) {
    case 'welcome':
      app.welcome = m;
      view.setCrane(m.crane);
      buildModes(m);
      $('simPanel').hidden = m.backend !== 'sim';
      subscribeStreams(m);
      render();
      break;
    case 'status':
      app.lastStatus = m;
      app.lastStatusAt = performance.now();
      view.setQ(m.q, m.gripper);
      if (!app.goal && m.goal) { app.goal = { ...m.goal }; view.setGoal(app.goal); renderGoal(); }
      render();
      break;
    case 'horizon': app.horizon = m; view.setHorizon(m); break;
    case 'reference': app.reference = m; if (!app.lastStatus || app.lastStatus.mode === 'auto') view.setReference(m); break;
    case 'map': app.map = m; view.setVoxels(m); break;
    case 'event': events.add(m); break;
    case 'ack': break;
  }
}

// Sends a command and shows its ack; returns the ack.
async function command(msg, show = true) {
  if (!conn) return null;
  const ack = await conn.send(msg);
  if (ack) {
    const entry = { ...ack, command: msg.type };
    app.lastAck = entry;
    app.acks.push(entry);
    if (app.acks.length > 50) app.acks.shift();
    if (!ack.ok && show) events.addLocal('refusal', `${msg.type}: ${refusalText(ack)}`);
  }
  return ack;
}

function refusalText(ack) {
  if (!ack || ack.ok) return '';
  const e = ack.error || {};
  const words = REFUSAL_WORDS[e.code];
  return words ? `${words} (${e.code})${e.message && e.message !== e.code ? ': ' + e.message : ''}` : `${e.code}: ${e.message || ''}`;
}

// --- goal selection ---
function placeGoal(p) {
  const prev = app.goal;
  app.goal = { x: round(p.x, 2), y: round(p.y, 2), z: prev ? prev.z : 1.5, yaw: prev ? prev.yaw : 0 };
  view.setGoal(app.goal);
  cancelConfirm();
  $('ack').textContent = 'Goal placed — not sent';
  $('ack').className = 'hint';
  renderGoal();
}
const round = (x, d) => Math.round(x * 10 ** d) / 10 ** d;
function adjustGoal(dz, dyaw) {
  if (!app.goal) return;
  app.goal.z = round(Math.min(30, Math.max(0, app.goal.z + dz)), 2);
  let y = app.goal.yaw + dyaw;
  if (y > Math.PI) y -= 2 * Math.PI;
  if (y < -Math.PI) y += 2 * Math.PI;
  app.goal.yaw = round(y, 4);
  view.setGoal(app.goal);
  cancelConfirm();
  renderGoal();
}
$('zUp').onclick = () => adjustGoal(0.1, 0);
$('zDown').onclick = () => adjustGoal(-0.1, 0);
$('yawUp').onclick = () => adjustGoal(0, Math.PI / 12);
$('yawDown').onclick = () => adjustGoal(0, -Math.PI / 12);

function renderGoal() {
  const g = app.goal;
  $('goalXY').textContent = g ? `x ${fmt(g.x, 2)}  y ${fmt(g.y, 2)} m` : 'none';
  $('goalZ').textContent = g ? `${fmt(g.z, 1)} m` : '–';
  $('goalYaw').textContent = g ? `${Math.round((g.yaw * 180) / Math.PI)}°` : '–';
  $('sendGoal').disabled = !g || app.connState !== 'connected';
}

function cancelConfirm() {
  $('sendGoal').hidden = false; $('confirmGoal').hidden = true; $('cancelGoal').hidden = true;
}
$('sendGoal').onclick = () => {
  if (!app.goal) return;
  $('sendGoal').hidden = true; $('confirmGoal').hidden = false; $('cancelGoal').hidden = false;
  $('confirmGoal').textContent = `Confirm: move to ${fmt(app.goal.x, 1)}, ${fmt(app.goal.y, 1)}, ${fmt(app.goal.z, 1)}`;
};
$('cancelGoal').onclick = cancelConfirm;
$('confirmGoal').onclick = async () => {
  cancelConfirm();
  const pose = { ...app.goal };
  app.sentGoal = pose;
  $('ack').textContent = 'Sent — waiting for the server…';
  $('ack').className = 'hint';
  const ack = await command({ type: 'goal', pose });
  $('ack').textContent = ack.ok ? 'Goal accepted' : `Goal refused: ${refusalText(ack)}`;
  $('ack').className = ack.ok ? 'ack-ok' : 'ack-bad';
};
$('resume').onclick = async () => {
  const ack = await command({ type: 'resume' });
  $('ack').textContent = ack.ok ? 'Resumed' : `Resume refused: ${refusalText(ack)}`;
  $('ack').className = ack.ok ? 'ack-ok' : 'ack-bad';
};

// STOP: always enabled; sent even when the link looks lost (the socket may still carry it).
$('stop').onclick = async () => {
  events.addLocal('command', 'STOP pressed');
  const ack = await command({ type: 'stop' });
  if (ack && !ack.ok) $('ack').textContent = `STOP not confirmed: ${refusalText(ack)}`;
};

// --- modes and authority ---
function buildModes(w) {
  const box = $('modes');
  box.innerHTML = '';
  for (const mode of ALL_MODES) {
    const b = document.createElement('button');
    b.type = 'button';
    b.dataset.mode = mode;
    const offered = (w.modes || []).includes(mode);
    b.disabled = !offered;
    b.innerHTML = offered ? MODE_WORDS[mode] : `${MODE_WORDS[mode]}<br><small>not offered</small>`;
    b.onclick = () => command({ type: 'mode', mode });
    box.appendChild(b);
  }
}
$('claim').onclick = () => command({ type: 'claim' });

// --- the simulated joystick ---
// Five sticks and the enable button; while any is off neutral (and for 0.5 s after), the
// page streams `joystick` at 20 Hz. A stick springs back to neutral when let go. The
// connection's Worker repeats the latest state for up to STICK_HOLD_MS after the page last
// refreshed it (the page refreshes every 50 ms): a page stalled by drawing or a screenshot
// keeps the stream steady; a page frozen for longer lets it lapse, and the server's
// joystick watchdog (0.2 s) stops the crane.
const AXIS_WORDS = {
  tip: ['Slew', 'Radial', 'Vertical', 'Rotator', '(unused)'],
  other: ['Slew', 'Boom', 'Arm', 'Telescope', 'Rotator'],
};
const STICK_HOLD_MS = 1000;
const joy = { axes: [0, 0, 0, 0, 0], enable: false, timer: null, neutralSince: 0 };
function joystickTick() {
  const active = joy.enable || joy.axes.some((a) => a !== 0);
  if (active) joy.neutralSince = 0;
  else if (!joy.neutralSince) joy.neutralSince = performance.now();
  if (!active && performance.now() - joy.neutralSince > 500) {
    clearInterval(joy.timer);
    joy.timer = null;
    if (conn) conn.stream(null);
    return;
  }
  if (conn) conn.stream({ type: 'joystick', axes: joy.axes.slice(), enable: joy.enable }, 50, STICK_HOLD_MS);
}
function joystickChanged() {
  if (!joy.timer) {
    joy.neutralSince = 0;
    joystickTick();
    joy.timer = setInterval(joystickTick, 50);
  }
}
for (let i = 0; i < 5; i++) {
  const input = $(`joy${i}`);
  input.addEventListener('input', () => { joy.axes[i] = Number(input.value); joystickChanged(); });
  const release = () => { input.value = '0'; joy.axes[i] = 0; joystickChanged(); };
  for (const ev of ['pointerup', 'pointercancel', 'touchend', 'lostpointercapture']) input.addEventListener(ev, release);
}
{
  const b = $('enable');
  const set = (on) => { joy.enable = on; b.classList.toggle('on', on); joystickChanged(); };
  b.addEventListener('pointerdown', (e) => { e.preventDefault(); set(true); });
  for (const ev of ['pointerup', 'pointercancel', 'pointerleave']) b.addEventListener(ev, () => { if (joy.enable) set(false); });
}
// A page that goes to the background (its timers throttled to 1 Hz, its sliders out of
// reach) lets go of every stick and the enable button.
document.addEventListener('visibilitychange', () => {
  if (!document.hidden) return;
  for (let i = 0; i < 5; i++) { $(`joy${i}`).value = '0'; joy.axes[i] = 0; }
  joy.enable = false;
  $('enable').classList.remove('on');
  joystickChanged();
});
function renderJoystick(s) {
  // The global plan belongs to auto mode: hidden in the joystick modes, shown again in auto.
  if (s.mode !== app.shownMode) {
    app.shownMode = s.mode;
    view.setReference(s.mode === 'auto' ? app.reference : null);
  }
  const words = s.mode === 'tip' ? AXIS_WORDS.tip : AXIS_WORDS.other;
  words.forEach((w, i) => { $(`joyLabel${i}`).textContent = w; });
  const driving = s.mode !== 'auto' && s.state === 'moving';
  const held = driving && typeof s.gate === 'number' && s.gate < 0.95;
  const looking = s.mode === 'auto' && (s.state === 'moving' || s.state === 'planning') && s.plan_provisional;
  $('gate').textContent = looking
    ? `Looking ahead: the way leads through space the sensors have not seen yet${s.looks ? ` (looked again ${s.looks}×)` : ''}`
    : !held ? ''
    : s.gate_reason === 'unobserved'
      ? `Held at space the sensors have not seen: ${Math.round(100 * s.gate)} % of the stick${s.gate_link ? ` (${s.gate_link})` : ''}`
      : `Assist holds back: ${Math.round(100 * s.gate)} % of the stick${s.gate_link ? ` (${s.gate_link})` : ''}`;
}

// --- simulation controls ---
let obstacleCount = 0;
$('pull').onclick = () => {
  const q0 = app.lastStatus ? app.lastStatus.q[0] : 0;
  command({ type: 'disturb', force: [round(-300 * Math.sin(q0), 1), round(300 * Math.cos(q0), 1), 0], duration: 0.3 });
};
function addBox(center, height) {
  obstacleCount += 1;
  const id = `box-${conn.idPrefix}-${obstacleCount}`;
  const box = { center: [round(center[0], 2), round(center[1], 2), round(height / 2, 2)], size: [0.6, 0.6, round(height, 2)], yaw: 0 };
  command({ type: 'scene', id, op: 'add', box }).then((ack) => {
    if (!ack.ok) return;
    app.obstacles.push({ id, ...box });
    view.setObstacle(id, box);
    renderObstacles();
  });
}
$('boxAtGoal').onclick = () => { if (app.goal) addBox([app.goal.x, app.goal.y], Math.max(0.5, app.goal.z - 0.6)); };
$('boxOnPath').onclick = () => {
  const s = app.lastStatus;
  if (!s) return;
  let p = null;
  const ref = app.reference;
  if (ref && ref.frames.length > 2 && (s.state === 'moving' || s.state === 'planning')) {
    // Ahead of the gripper on the reference: from the closest reference point, 1.5 m of
    // path further (or half the rest when less is left), never closer than 1 m to the goal.
    const pts = ref.frames.map((f) => f.points[f.points.length - 1]);
    const d3 = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    const g = [s.gripper.x, s.gripper.y, s.gripper.z];
    let k = 0;
    pts.forEach((q, i) => { if (d3(q, g) < d3(pts[k], g)) k = i; });
    const cum = [0];
    for (let i = k + 1; i < pts.length; i++) cum.push(cum[cum.length - 1] + d3(pts[i], pts[i - 1]));
    const rest = cum[cum.length - 1];
    const target = Math.min(1.5, rest / 2);
    let j = k;
    while (j + 1 < pts.length && cum[j - k] < target && d3(pts[j + 1], pts[pts.length - 1]) > 1.0) j++;
    p = pts[j];
  } else {
    const g = app.goal || app.sentGoal;
    if (!g) return;
    p = [(s.gripper.x + g.x) / 2, (s.gripper.y + g.y) / 2, (s.gripper.z + g.z) / 2];
  }
  addBox([p[0], p[1]], Math.max(1.0, p[2] + 1.0));
};
function renderObstacles() {
  const box = $('obstacleList');
  box.innerHTML = '';
  app.obstacles.forEach((o, k) => {
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = `Remove box ${k + 1}`;
    b.onclick = async () => {
      const ack = await command({ type: 'scene', op: 'remove', object_id: o.id });
      if (ack.ok || (ack.error && ack.error.code === 'unknown_object')) {
        app.obstacles = app.obstacles.filter((x) => x.id !== o.id);
        view.setObstacle(o.id, null);
        renderObstacles();
      }
    };
    box.appendChild(b);
  });
}

// --- view controls ---
$('topView').onclick = () => { view.setTopView(!view.topView); $('topView').classList.toggle('on', view.topView); };
function sliceSubscribe() {
  $('sliceZ').textContent = app.sliceOn ? `z ${app.sliceZ.toFixed(1)} m` : '';
  if (app.welcome && (app.welcome.streams || []).includes('edf_slice')) {
    command({ type: 'subscribe', streams: { edf_slice: app.sliceOn ? { rate_hz: 1, z: app.sliceZ } : { rate_hz: 0 } } }, false);
  }
  if (!app.sliceOn) view.setSlice(null);
}
$('sliceToggle').onclick = () => { app.sliceOn = !app.sliceOn; $('sliceToggle').classList.toggle('on', app.sliceOn); sliceSubscribe(); };
$('sliceUp').onclick = () => { app.sliceZ = Math.min(10, app.sliceZ + 0.5); if (app.sliceOn) sliceSubscribe(); };
$('sliceDown').onclick = () => { app.sliceZ = Math.max(0, app.sliceZ - 0.5); if (app.sliceOn) sliceSubscribe(); };

// --- rendering of the panels ---
const clearanceEls = LINKS.map((name) => {
  const row = document.createElement('div');
  row.className = 'bar';
  row.innerHTML = `<span>${name}</span><div class="track"><div class="fill"></div></div><span class="num">–</span>`;
  $('clearance').appendChild(row);
  return { fill: row.querySelector('.fill'), num: row.querySelector('.num') };
});

function render() {
  const s = app.lastStatus;
  renderBanner($('banner'), { connState: app.connState, connReason: app.connReason, status: s, role: 'operator' });
  renderGoal();
  if (!s) return;
  $('progressBar').style.width = `${Math.round(100 * Math.min(1, Math.max(0, s.progress || 0)))}%`;
  $('eta').textContent = s.eta === null || s.eta === undefined || s.state === 'idle' ? '–' : `${Math.max(0, s.eta).toFixed(0)} s`;
  s.clearance.forEach((c, i) => {
    const e = clearanceEls[i];
    e.num.textContent = fmt(c, 2);
    e.fill.style.width = `${Math.round(100 * Math.min(1, Math.max(0, c) / 2))}%`;
    e.fill.className = `fill${c < 0.2 ? ' bad' : c < 0.5 ? ' warn' : ''}`;
  });
  const [sp, sr] = s.sway_angles;
  const scale = 50 / (5 * Math.PI / 180);
  const cx = Math.max(-50, Math.min(50, sr * scale)), cy = Math.max(-50, Math.min(50, -sp * scale));
  $('swayDot').setAttribute('cx', cx.toFixed(1));
  $('swayDot').setAttribute('cy', cy.toFixed(1));
  $('swayText').textContent = `${((sp * 180) / Math.PI).toFixed(1)}° / ${((sr * 180) / Math.PI).toFixed(1)}°`;
  for (const b of $('modes').children) b.classList.toggle('on', b.dataset.mode === s.mode);
  renderJoystick(s);
  const w = app.welcome;
  if (w) {
    const holder = s.authority_holder;
    const mine = holder === w.session;
    $('authority').textContent = mine ? 'This display holds command authority' : holder ? `Authority held by ${holder}` : 'Nobody holds command authority';
    $('claim').hidden = mine;
  }
}

start();
