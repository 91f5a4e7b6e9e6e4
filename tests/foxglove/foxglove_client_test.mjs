// The live Foxglove view (/foxglove) as Foxglove's own client library sees it: a
// `craneassist serve --sim` on a free port, read with @foxglove/ws-protocol's FoxgloveClient
// over `ws`, every channel subscribed, received and decoded, each message checked against
// @foxglove/schemas' JSON schema of its name (and against the schema the server advertised);
// the frame transforms composed and compared with the MPC's own skeleton; the token, the
// subprotocol, read-only, the session cap and the slow-client policy.
// Usage: node tests/foxglove/foxglove_client_test.mjs --bin build/server/craneassist
// Exit code 0 when every check passes.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import Ajv2020 from 'ajv/dist/2020.js';
import WebSocket from 'ws';
import wsProtocol from '@foxglove/ws-protocol';
import FoxgloveSchemas from '@foxglove/schemas/jsonschema.js';

const { FoxgloveClient } = wsProtocol;

const HERE = path.dirname(fileURLToPath(import.meta.url));
const REPO = path.resolve(HERE, '../..');
const args = process.argv.slice(2);
const argValue = (name) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : undefined; };
const BIN = path.resolve(argValue('--bin') || path.join(REPO, 'build/server/craneassist'));
// --sanitized: the service is a sanitizer build, several times slower. Waits are longer,
// and rates and delays are not judged (the sanitizer's reports are), only that they flow.
const SANITIZED = args.includes('--sanitized');
const PATIENCE = SANITIZED ? 6 : 1;
const OPERATOR = 'cab-operator-token-change-me', VIEWER = 'remote-viewer-token-change-me';
const TOPICS = ['/joint_states', '/tf', '/status', '/events', '/log', '/crane', '/horizon', '/reference', '/lidar/points', '/edf_slice'];
const BODIES = ['column', 'boom', 'arm', 'telescope', 'cross', 'link', 'gripper'];

const t0 = Date.now();
const log = (...a) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1).padStart(5)} s]`, ...a);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
let failures = 0;
function check(ok, what) {
  if (ok) log(`ok   ${what}`);
  else { failures++; log(`FAIL ${what}`); }
}

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => resolve(port)); });
  });
}

async function startServer(dir) {
  const port = await freePort();
  const cfgDir = path.join(REPO, 'deploy/config');
  const c = JSON.parse(fs.readFileSync(path.join(cfgDir, 'server.json'), 'utf8'));
  const abs = (p) => (path.isAbsolute(p) ? p : path.resolve(cfgDir, p));
  c.port = port;
  c.blackbox = { ...c.blackbox, path: path.join(dir, 'blackbox.db') };
  c.web_root = abs(c.web_root);
  c.foxglove = { ...c.foxglove, max_sessions: 3, cloud_hz: 2, edf_hz: 1 };
  for (const k of ['crane', 'mpc', 'navigator', 'perception']) c.backend[k] = abs(c.backend[k]);
  c.backend.sim.scene = path.join(REPO, 'deploy/scenes/yard_open.json');
  if (c.backend.crane_io) c.backend.crane_io.can_config = abs(c.backend.crane_io.can_config);
  const file = path.join(dir, 'server.json');
  fs.writeFileSync(file, JSON.stringify(c, null, 1));
  const out = fs.openSync(path.join(dir, 'server.log'), 'w');
  const proc = spawn(BIN, ['serve', '--config', file, '--sim', '--port', String(port)], { stdio: ['ignore', out, out] });
  for (let i = 0; i < 150; i++) {
    if (proc.exitCode !== null) throw new Error(`server exited: ${fs.readFileSync(path.join(dir, 'server.log'), 'utf8').slice(-2000)}`);
    try { if ((await fetch(`http://127.0.0.1:${port}/health`)).ok) break; } catch { /* not yet */ }
    await sleep(100);
  }
  return { proc, port };
}

// The upgrade's HTTP answer when it is refused (ws's 'unexpected-response'), else 101.
function upgradeStatus(url, protocols, headers = {}) {
  return new Promise((resolve) => {
    const ws = new WebSocket(url, protocols, { headers });
    ws.on('unexpected-response', (_req, res) => { resolve(res.statusCode); ws.terminate(); });
    ws.on('open', () => { resolve(101); ws.close(); });
    ws.on('error', () => {});
  });
}

function foxgloveClient(url, headers = {}) {
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL], { headers });
  const client = new FoxgloveClient({ ws });
  const state = { ws, client, info: null, channels: new Map(), bySub: new Map(), got: new Map(), statuses: [], closed: false };
  client.on('serverInfo', (i) => { state.info = i; });
  client.on('advertise', (chs) => { for (const ch of chs) state.channels.set(ch.id, ch); });
  client.on('status', (s) => state.statuses.push(s));
  client.on('close', () => { state.closed = true; });
  client.on('message', ({ subscriptionId, timestamp, data }) => {
    const ch = state.bySub.get(subscriptionId);
    if (!ch) return;
    const text = new TextDecoder().decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    if (!state.got.has(ch.topic)) state.got.set(ch.topic, []);
    state.got.get(ch.topic).push({ timestamp, msg: JSON.parse(text), bytes: data.byteLength });
  });
  return state;
}

async function waitUntil(fn, ms, what) {
  ms *= PATIENCE;
  const end = Date.now() + ms;
  while (Date.now() < end) { if (fn()) return true; await sleep(50); }
  log(`(waited ${ms} ms for ${what})`);
  return false;
}

// An operator on /ws: hello, claim, a goal, heartbeats (so that a plan is followed).
async function operatorGoal(port) {
  const ws = new WebSocket(`ws://127.0.0.1:${port}/ws`, { headers: { Origin: `http://127.0.0.1:${port}` } });
  const acks = [];
  ws.on('message', (m) => { const j = JSON.parse(m.toString()); if (j.type === 'ack') acks.push(j); });
  await new Promise((r, j) => { ws.once('open', r); ws.once('error', j); });
  ws.send(JSON.stringify({ type: 'hello', role: 'operator', token: OPERATOR, client: 'foxglove test' }));
  await sleep(200);
  ws.send(JSON.stringify({ type: 'claim', id: 'c1' }));
  const beat = setInterval(() => ws.send(JSON.stringify({ type: 'heartbeat' })), 150);
  const goal = () => ws.send(JSON.stringify({ type: 'goal', id: 'g1', pose: { x: 4.0, y: 3.5, z: 1.8, yaw: 0.3 } }));
  return { ws, acks, goal, stop: () => { clearInterval(beat); ws.close(); } };
}

// Composes /tf from world to `frame`: its origin in world.
function originInWorld(transforms, frame) {
  const parent = new Map(transforms.map((t) => [t.child_frame_id, t]));
  const chain = [];
  for (let f = frame; f !== 'world'; f = parent.get(f).parent_frame_id) {
    if (!parent.has(f)) return null;
    chain.unshift(parent.get(f));
  }
  let p = [0, 0, 0], q = [0, 0, 0, 1];  // world pose of the current frame
  const rot = (q, v) => {  // q * v * q^-1
    const [x, y, z, w] = q;
    const uv = [y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]];
    const uuv = [y * uv[2] - z * uv[1], z * uv[0] - x * uv[2], x * uv[1] - y * uv[0]];
    return [v[0] + 2 * (w * uv[0] + uuv[0]), v[1] + 2 * (w * uv[1] + uuv[1]), v[2] + 2 * (w * uv[2] + uuv[2])];
  };
  const mul = (a, b) => [a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1], a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
    a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3], a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]];
  for (const t of chain) {
    const d = rot(q, [t.translation.x, t.translation.y, t.translation.z]);
    p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
    q = mul(q, [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]);
  }
  return p;
}

async function main() {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'craneassist-foxglove-'));
  const { proc, port } = await startServer(dir);
  const base = `ws://127.0.0.1:${port}/foxglove`;
  const sub = [FoxgloveClient.SUPPORTED_SUBPROTOCOL];
  try {
    // The door: the subprotocol, and a token.
    check((await upgradeStatus(base, sub)) === 401, 'no token: 401');
    check((await upgradeStatus(`${base}?token=wrong`, sub)) === 401, 'a wrong token: 401 (after the backoff)');
    check((await upgradeStatus(`${base}?token=${VIEWER}`, ['something.else'])) === 400, 'another subprotocol: 400');
    await sleep(1200);  // the wrong tokens' backoff for this address is short; let it pass

    const op = await operatorGoal(port);
    const fox = foxgloveClient(`${base}?token=${VIEWER}`);
    await waitUntil(() => fox.info && fox.channels.size > 0, 5000, 'serverInfo and advertise');
    check(fox.info && fox.info.capabilities.length === 0, `serverInfo '${fox.info?.name}': read-only (no capabilities)`);
    const topics = [...fox.channels.values()].map((c) => c.topic);
    check(TOPICS.every((t) => topics.includes(t)), `advertise: ${topics.join(' ')}`);
    const ajv = new Ajv2020({ strict: false, allErrors: true });
    const canonical = new Map(Object.values(FoxgloveSchemas).filter((s) => s && s.title).map((s) => [s.title, ajv.compile(s)]));
    const advertised = new Map();
    for (const ch of fox.channels.values()) {
      check(ch.encoding === 'json' && ch.schemaEncoding === 'jsonschema', `${ch.topic}: json with a JSON schema (${ch.schemaName})`);
      advertised.set(ch.topic, ajv.compile(JSON.parse(ch.schema)));
      if (ch.schemaName.startsWith('foxglove.')) check(canonical.has(ch.schemaName), `${ch.schemaName} is one of @foxglove/schemas`);
      const subId = fox.client.subscribe(ch.id);
      fox.bySub.set(subId, ch);
    }
    await sleep(1500);  // a mapped yard before the goal
    op.goal();
    // Under a sanitizer a plan can take minutes: there /reference is not waited for.
    const expected = SANITIZED ? TOPICS.filter((t) => t !== '/reference') : TOPICS;
    const allIn = await waitUntil(() => expected.every((t) => fox.got.has(t)), 20000, 'a message on every channel');
    check(allIn, `a message on every channel (missing: ${expected.filter((t) => !fox.got.has(t)).join(' ') || 'none'})`);
    for (const [topic, msgs] of fox.got) {
      const ch = [...fox.channels.values()].find((c) => c.topic === topic);
      const bad = msgs.filter((m) => !advertised.get(topic)(m.msg));
      check(bad.length === 0, `${topic}: ${msgs.length} messages match the advertised schema`);
      const v = canonical.get(ch.schemaName);
      if (v) {
        const wrong = msgs.filter((m) => !v(m.msg));
        check(wrong.length === 0, `${topic}: every message is a valid ${ch.schemaName} by @foxglove/schemas${wrong.length ? ' ' + JSON.stringify(v.errors).slice(0, 300) : ''}`);
      }
      const ts = msgs.map((m) => Number(m.timestamp) / 1e9);
      check(ts.every((t) => Math.abs(t - Date.now() / 1000) < 60 * PATIENCE), `${topic}: timestamps are UTC now`);
    }
    // The content.
    const js = fox.got.get('/joint_states').at(-1).msg;
    check(js.joints.length === 7 && js.joints.every((j) => typeof j.name === 'string' && Number.isFinite(j.position)), `joint states: ${js.joints.map((j) => j.name).join(', ')}`);
    const tf = fox.got.get('/tf').at(-1).msg.transforms;
    const children = tf.map((t) => t.child_frame_id);
    check(BODIES.every((b) => children.includes(b)) && children.includes('column_avia_left'), `tf frames: ${children.join(', ')}`);
    const hz = fox.got.get('/horizon').at(-1).msg.entities[0];
    check(hz.id === 'horizon' && hz.lines.length >= 2, `horizon: ${hz.lines.length} line strips`);
    if (fox.got.has('/reference') || !SANITIZED) {
      const ref = fox.got.get('/reference')?.at(-1).msg.entities[0];
      check(ref && ref.id === 'reference' && ref.lines[0].points.length >= 2, `reference: the plan's grapple path of ${ref?.lines[0].points.length} points`);
    } else {
      log('(sanitized: no plan yet, /reference not judged)');
    }
    const crane = fox.got.get('/crane').at(-1).msg.entities[0];
    check(crane.spheres.length >= 10, `crane: ${crane.spheres.length} collision spheres`);
    // The telescope frame's origin, composed from /tf, where the MPC's own skeleton puts the
    // telescope tip now (the first horizon frame's third point), to a few centimetres.
    const lastTf = fox.got.get('/tf').at(-1), lastHz = fox.got.get('/horizon').at(-1);
    const tip = originInWorld(lastTf.msg.transforms, 'telescope');
    const first = lastHz.msg.entities[0].lines.find((l) => l.points.length === 4);
    const mpcTip = first ? first.points[2] : null;
    const gap = tip && mpcTip ? Math.hypot(tip[0] - mpcTip.x, tip[1] - mpcTip.y, tip[2] - mpcTip.z) : Infinity;
    check(gap < 0.25, `the telescope frame from /tf lies ${(100 * gap).toFixed(1)} cm from the MPC skeleton's tip`);
    const pc = fox.got.get('/lidar/points').at(-1).msg;
    const nPoints = Buffer.from(pc.data, 'base64').length / pc.point_stride;
    check(pc.point_stride === 12 && nPoints > 100 && nPoints <= 5000, `point cloud: ${nPoints} points (at most 5000)`);
    const grid = fox.got.get('/edf_slice').at(-1).msg;
    const cells = Buffer.from(grid.data, 'base64').length / grid.cell_stride;
    check(grid.column_count > 0 && cells % grid.column_count === 0, `edf slice: ${grid.column_count} x ${cells / grid.column_count} cells`);
    const log0 = fox.got.get('/log').map((m) => m.msg.message);
    check(log0.length > 0 && (SANITIZED || log0.some((m) => /plan|goal|state/i.test(m))), `log: ${log0.length} lines, e.g. "${log0.at(-1)}"`);
    log(`received: ${[...fox.got].map(([t, m]) => `${t} ${m.length}`).join(', ')}`);
    await sleep(2000);
    for (const topic of ['/status', '/tf', '/joint_states', '/horizon']) {
      const ts = fox.got.get(topic).map((m) => Number(m.timestamp) / 1e9);
      const hz = (ts.length - 1) / (ts.at(-1) - ts[0]);
      check(SANITIZED ? hz > 0 : hz > 8 && hz < 12, `${topic} every control cycle: ${hz.toFixed(1)} Hz over ${ts.length} messages`);
    }

    // Read-only: publishing is refused with a status, and the connection stays.
    const before = fox.statuses.length;
    fox.ws.send(JSON.stringify({ op: 'advertise', channels: [{ id: 1, topic: '/cmd', encoding: 'json', schemaName: 'x' }] }));
    fox.ws.send(Buffer.from([1, 1, 0, 0, 0, 123]));
    fox.ws.send('not json');
    await waitUntil(() => fox.statuses.length >= before + 3, 3000, 'status answers');
    check(fox.statuses.length >= before + 3 && fox.statuses.slice(before).every((s) => s.level >= 1), `read-only: ${fox.statuses.slice(before).map((s) => s.message).join(' | ')}`);
    check(!fox.closed, 'the connection stays open after refused ops');

    // The cap: max_sessions (3 here) Foxglove connections; the next is refused; the operator is not.
    const more = [foxgloveClient(`${base}?token=${VIEWER}`), foxgloveClient(base, { Authorization: `Bearer ${OPERATOR}` })];
    await waitUntil(() => more.every((m) => m.info), 5000, 'two more Foxglove clients');
    check(more.every((m) => m.info), 'a Bearer header opens it too (the third connection)');
    check((await upgradeStatus(`${base}?token=${VIEWER}`, sub)) === 503, 'a fourth Foxglove connection: 503 (max_sessions)');
    const health = await (await fetch(`http://127.0.0.1:${port}/health`, { headers: { Authorization: `Bearer ${OPERATOR}` } })).json();
    check(health.foxglove && health.foxglove.sessions === 3 && health.foxglove.cycle_cpu_us_max > 0, `health: ${JSON.stringify(health.foxglove)} (per control cycle, the network thread's encoding and hand-over for the Foxglove channels: cycle_us wall time, preemption included; cycle_cpu_us its CPU time)`);
    // (Under a sanitizer the map may be too old for a goal: then an answer is all that is judged.)
    check(op.acks.some((a) => a.id === 'g1' && (SANITIZED || !a.error)), `the operator kept command authority and its goal was acked (${JSON.stringify(op.acks.find((a) => a.id === 'g1')?.error ?? 'ok')})`);

    // A client that stops reading: latest-only messages wait, then the session is closed
    // (write_stall_s) while the others go on.
    const slow = more[0];
    for (const ch of slow.channels.values()) slow.bySub.set(slow.client.subscribe(ch.id), ch);
    await sleep(500);
    slow.ws._socket.pause();
    const paused = Date.now();
    const detailed = async () => (await fetch(`http://127.0.0.1:${port}/health`, { headers: { Authorization: `Bearer ${OPERATOR}` } })).json();
    let h2 = await detailed();
    while (h2.foxglove.sessions > 2 && Date.now() - paused < 40000 * PATIENCE) { await sleep(250); h2 = await detailed(); }
    const closedAfter = (Date.now() - paused) / 1000;
    // (Under a sanitizer less data flows: the keep-alive's 20 s may close it before the write stall does.)
    check(h2.foxglove.sessions === 2 && (SANITIZED || h2.connections.closed_slow >= 1) && closedAfter < 35 * PATIENCE,
          `a client that stopped reading was closed after ${closedAfter.toFixed(1)} s (the socket buffers fill, then write_stall_s 5; closed_slow ${h2.connections.closed_slow}; ${h2.foxglove.replaced} latest-only messages replaced meanwhile)`);
    const n0 = fox.got.get('/status').length;
    await sleep(1000 * PATIENCE);
    check(fox.got.get('/status').length - n0 >= 5, `the reading client went on (${fox.got.get('/status').length - n0} statuses in ${PATIENCE} s)`);
    op.stop();
    fox.client.close();
    more[1].client.close();
  } finally {
    proc.kill('SIGTERM');
    if (proc.exitCode === null && proc.signalCode === null) await new Promise((r) => proc.once('exit', r));
  }
  // The service's own verdict: a clean exit after SIGTERM, and no sanitizer report in its log.
  const serverLog = fs.readFileSync(path.join(dir, 'server.log'), 'utf8');
  const report = /(ThreadSanitizer|AddressSanitizer|LeakSanitizer|runtime error:).*/.exec(serverLog);
  check(proc.exitCode === 0 && !report, `the service exited with ${proc.exitCode ?? proc.signalCode} after SIGTERM${report ? `; its log: ${report[0]}` : ', nothing in its log from a sanitizer'}`);
  log(failures === 0 ? 'foxglove: all checks passed' : `foxglove: ${failures} checks failed (server log: ${dir}/server.log)`);
  process.exit(failures === 0 ? 0 : 1);
}

main().catch((e) => { console.error(e); process.exit(1); });
