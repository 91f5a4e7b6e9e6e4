// Browser tests of the cab display and the dashboard: Playwright (playwright-core) driving
// Debian's Chromium against `craneassist serve --sim` on a free port with a temporary
// config. Usage: node web/test/run.mjs [--bin PATH] [--keep]. Needs web/dist (npx vite build).
// Screenshots go to artifacts/screenshots/. Exit code 0 when every test passes.
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import https from 'node:https';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { decodeEdfSlice } from '../src/protocol.js';
import { runFleetTests, FLEET_TEST_COUNT } from './fleet_test.mjs';

const HERE = path.dirname(fileURLToPath(import.meta.url));
const REPO = path.resolve(HERE, '../..');
const args = process.argv.slice(2);
const argValue = (name) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : undefined; };
const BIN = argValue('--bin') || process.env.CRANEASSIST_BIN || [
  path.join(REPO, process.env.BUILD_DIR || 'build', 'server/craneassist'),
  path.join(REPO, 'build/server/craneassist'),
].find((p) => fs.existsSync(p));
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const DIST = path.join(REPO, 'web/dist');
const SHOTS = path.join(REPO, 'artifacts/screenshots');
const PORT_MIN = Number(process.env.WEB_TEST_PORT_MIN || 18100), PORT_MAX = Number(process.env.WEB_TEST_PORT_MAX || 18199);
const OPERATOR = 'cab-operator-token-change-me', VIEWER = 'remote-viewer-token-change-me';
const SCENE = path.join(REPO, 'deploy/scenes/yard_open.json');

const t0 = Date.now();
const log = (...a) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1).padStart(5)} s]`, ...a);

function portFree(port) {
  return new Promise((resolve) => {
    const s = net.createServer();
    s.once('error', () => resolve(false));
    s.listen(port, '127.0.0.1', () => s.close(() => resolve(true)));
  });
}
async function freePort() {
  const span = PORT_MAX - PORT_MIN + 1;
  const start = Math.floor(Math.random() * span);
  for (let k = 0; k < span; k++) {
    const p = PORT_MIN + ((start + k) % span);
    if (await portFree(p)) return p;
  }
  throw new Error(`no free port in ${PORT_MIN}-${PORT_MAX}`);
}

// A certificate for 127.0.0.1 from the shipped deploy/make-cert.sh, in `dir`.
function makeCertificate(dir) {
  execFileSync('bash', [path.join(REPO, 'deploy/make-cert.sh'), '--out', dir, '--name', '127.0.0.1', '--name', 'localhost', '--days', '2'], { stdio: 'ignore' });
  return { certificate: path.join(dir, 'craneassist.crt'), private_key: path.join(dir, 'craneassist.key') };
}

// GET over HTTPS trusting only `ca` (the test's certificate); resolves with the status.
function httpsStatus(url, ca) {
  return new Promise((resolve, reject) => {
    const req = https.get(url, { ca }, (res) => { res.resume(); resolve(res.statusCode); });
    req.on('error', reject);
    req.setTimeout(2000, () => req.destroy(new Error('timeout')));
  });
}

// A copy of deploy/config/server.json with absolute paths, this port and its origin; with
// `tls` ({certificate, private_key}) it serves HTTPS and WSS only.
function writeConfig(dir, port, perceptionFile, tls) {
  const cfgDir = path.join(REPO, 'deploy/config');
  const c = JSON.parse(fs.readFileSync(path.join(cfgDir, 'server.json'), 'utf8'));
  const abs = (p) => (path.isAbsolute(p) ? p : path.resolve(cfgDir, p));
  c.port = port;
  const scheme = tls ? 'https' : 'http';
  c.allowed_origins = [`${scheme}://127.0.0.1:${port}`, `${scheme}://localhost:${port}`];
  if (tls) c.tls = tls;
  c.blackbox = { ...c.blackbox, path: path.join(dir, `blackbox-${port}.db`) };
  c.web_root = DIST;
  for (const k of ['crane', 'mpc', 'navigator', 'perception']) if (c.backend[k]) c.backend[k] = abs(c.backend[k]);
  if (perceptionFile) c.backend.perception = perceptionFile;
  if (c.backend.sim && c.backend.sim.scene) c.backend.sim.scene = SCENE;
  if (c.backend.crane_io && c.backend.crane_io.can_config) c.backend.crane_io.can_config = abs(c.backend.crane_io.can_config);
  // Browser, software WebGL and server share this machine's cores: where the server has
  // the setting, its network thread runs real-time too, so that a busy machine cannot
  // delay the heartbeats it stamps into an operator_link_lost stop.
  if ('network_realtime_priority' in c && c.realtime_priority > 1 && !c.network_realtime_priority) c.network_realtime_priority = Math.max(1, c.realtime_priority - 5);
  const file = path.join(dir, 'server.json');
  fs.writeFileSync(file, JSON.stringify(c, null, 1));
  return file;
}

async function startServer(dir, perceptionFile, scene = SCENE, tls = null) {
  const port = await freePort();
  const config = writeConfig(dir, port, perceptionFile, tls);
  const out = fs.openSync(path.join(dir, `server-${port}.log`), 'w');
  const proc = spawn(BIN, ['serve', '--config', config, '--sim', '--scene', scene, '--port', String(port)], { stdio: ['ignore', out, out] });
  const base = `${tls ? 'https' : 'http'}://127.0.0.1:${port}`;
  const ca = tls ? fs.readFileSync(tls.certificate) : null;
  for (let i = 0; i < 100; i++) {
    if (proc.exitCode !== null) throw new Error(`server exited with ${proc.exitCode}: ${fs.readFileSync(path.join(dir, `server-${port}.log`), 'utf8').slice(-2000)}`);
    try {
      if (tls ? (await httpsStatus(`${base}/health`, ca)) === 200 : (await fetch(`${base}/health`)).ok) break;
    } catch { /* not yet */ }
    await sleep(100);
  }
  log(`server pid ${proc.pid} on ${base}`);
  return { proc, port, base, logFile: path.join(dir, `server-${port}.log`) };
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
function stopServer(s) {
  if (s && s.proc.exitCode === null && s.proc.signalCode === null) s.proc.kill('SIGKILL');
}

const results = [];
let heartbeat = null;
async function test(name, fn) {
  const start = Date.now();
  try {
    const note = await fn();
    results.push({ name, ok: true, ms: Date.now() - start, note: note || '' });
    log(`PASS ${name} (${((Date.now() - start) / 1000).toFixed(1)} s)${note ? ' — ' + note : ''}`);
    return true;
  } catch (e) {
    results.push({ name, ok: false, ms: Date.now() - start, note: e.message });
    log(`FAIL ${name}: ${e.message}`);
    return false;
  }
}
function assert(cond, msg) { if (!cond) throw new Error(msg); }
const state = (page) => page.evaluate(() => ({ state: craneassist.state, stop: craneassist.stopReason, banner: craneassist.bannerText, connected: craneassist.connected }));
const waitFor = (page, fn, arg, timeout, what) => page.waitForFunction(fn, arg, { timeout, polling: 50 }).catch(async (e) => {
  const s = await state(page).catch(() => ({}));
  throw new Error(`${what}: timed out after ${timeout} ms (page: ${JSON.stringify(s)})`);
});

// Opens a page and types its token into the page's prompt, as a person would: tokens are
// never put into URLs.
async function login(page, url, token) {
  await page.goto(url);
  await page.locator('#tokenInput').waitFor({ state: 'visible', timeout: 10000 });
  await page.fill('#tokenInput', token);
  await page.press('#tokenInput', 'Enter');
}

// The 3D view scaled down to w × h pixels, as RGBA values (read in Node).
async function viewPixels(page, w, h) {
  return page.evaluate(([w, h]) => {
    const g = document.createElement('canvas');
    g.width = w; g.height = h;
    const ctx = g.getContext('2d');
    ctx.drawImage(document.querySelector('#view canvas'), 0, 0, w, h);
    return Array.from(ctx.getImageData(0, 0, w, h).data);
  }, [w, h]);
}

// Taps the ground at world (x, y) through the 3D view (a touch tap).
async function tapGround(page, x, y) {
  const p = await page.evaluate(([x, y]) => craneassist.worldToClient(x, y, 0), [x, y]);
  await page.touchscreen.tap(p.x, p.y);
  const g = await page.evaluate(() => craneassist.goal);
  assert(g && Math.hypot(g.x - x, g.y - y) < 0.15, `tap at (${x}, ${y}) placed goal ${JSON.stringify(g)}`);
  return g;
}
async function sendGoal(page, x, y) {
  const g = await tapGround(page, x, y);
  const nAcks = await page.evaluate(() => craneassist.acks.length);
  await page.tap('#sendGoal');
  await page.tap('#confirmGoal');
  await waitFor(page, (n) => craneassist.acks.length > n && craneassist.acks.some((a, i) => i >= n && a.command === 'goal'), nAcks, 5000, 'goal ack');
  const ack = await page.evaluate((n) => craneassist.acks.slice(n).find((a) => a.command === 'goal'), nAcks);
  assert(ack.ok, `goal refused: ${JSON.stringify(ack)}`);
  return { ...g, ...(await page.evaluate(() => craneassist.sentGoal)) };
}
const waitMoving = (page, timeout = 15000) => waitFor(page, () => craneassist.state === 'moving', null, timeout, 'state moving');

// Distance of point p from the polyline pts (3D).
function distToPolyline(p, pts) {
  let best = Infinity;
  for (let i = 0; i + 1 < pts.length; i++) {
    const a = pts[i], b = pts[i + 1];
    const ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    const ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    const l2 = ab[0] ** 2 + ab[1] ** 2 + ab[2] ** 2;
    const t = l2 > 0 ? Math.max(0, Math.min(1, (ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2)) : 0;
    best = Math.min(best, Math.hypot(ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]));
  }
  return best;
}

// Distance of point p from an axis-aligned box {center, size} (0 inside).
function boxDistance(p, box) {
  const d = [0, 1, 2].map((i) => Math.max(0, Math.abs(p[i] - box.center[i]) - box.size[i] / 2));
  return Math.hypot(...d);
}

async function main() {
  assert(BIN && fs.existsSync(BIN), `craneassist binary not found (build it, or pass --bin): ${BIN}`);
  assert(fs.existsSync(path.join(DIST, 'index.html')) && fs.existsSync(path.join(DIST, 'dashboard.html')), 'web/dist missing: run (cd web && npx vite build)');
  fs.mkdirSync(SHOTS, { recursive: true });
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'craneassist-web-'));
  let server = null, browser = null, cabPage = null;
  const consoleErrors = [];
  try {
    // The main server over HTTPS and WSS (the certificate deploy/make-cert.sh makes; the
    // browser is told to accept it, Node checks it); the observed-space one below over plain
    // HTTP on loopback, the other mode the service has.
    const tls = makeCertificate(path.join(dir, 'tls'));
    server = await startServer(dir, undefined, SCENE, tls);
    server.tls = tls;
    browser = await chromium.launch({
      executablePath: CHROMIUM,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking', '--use-gl=swiftshader', '--enable-unsafe-swiftshader'],
    });
    const cabCtx = await browser.newContext({ viewport: { width: 1280, height: 800 }, hasTouch: true, ignoreHTTPSErrors: true });
    const cab = await cabCtx.newPage();
    cabPage = cab;
    const dashCtx = await browser.newContext({ viewport: { width: 1440, height: 900 }, ignoreHTTPSErrors: true });
    const dash = await dashCtx.newPage();
    for (const [name, p] of [['cab', cab], ['dashboard', dash]]) {
      p.on('pageerror', (e) => consoleErrors.push(`${name}: ${e.message}`));
      p.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(`${name}: ${m.text()}`); });
    }

    await test('edf_slice decoder follows the byte table', async () => {
      const nx = 3, ny = 2, buf = new ArrayBuffer(56 + nx * ny), v = new DataView(buf), b = new Uint8Array(buf);
      b.set([0x43, 0x45, 0x44, 0x46]);
      v.setUint16(4, 1, true); v.setUint16(6, 56, true); v.setBigUint64(8, 42n, true); v.setFloat64(16, 12.5, true);
      v.setFloat32(24, 1.5, true); v.setFloat32(28, -2, true); v.setFloat32(32, 3, true); v.setFloat32(36, 0.25, true);
      v.setFloat32(40, 2, true); v.setUint32(44, nx, true); v.setUint32(48, ny, true);
      b.set([0, 51, 102, 153, 204, 255], 56); // a longer header (56) is skipped
      const d = decodeEdfSlice(buf);
      assert(d.version === 42 && d.stamp === 12.5 && d.z === 1.5 && d.x0 === -2 && d.y0 === 3 && d.resolution === 0.25 && d.maxDistance === 2 && d.nx === 3 && d.ny === 2, JSON.stringify(d));
      assert(d.cells[1 * nx + 2] === 255 && d.cells[1] === 51, 'cell order (x fastest)');
      const bad = (mut, why) => { const c = buf.slice(0); mut(new DataView(c)); let threw = false; try { decodeEdfSlice(c); } catch { threw = true; } assert(threw, why); };
      bad((w) => w.setUint8(0, 0x58), 'wrong magic accepted');
      bad((w) => w.setUint16(4, 2, true), 'other version accepted');
      bad((w) => w.setUint16(6, 40, true), 'short header length accepted');
      bad((w) => w.setUint32(44, 4, true), 'wrong cell count accepted');
      let threw = false; try { decodeEdfSlice(buf.slice(0, 6)); } catch { threw = true; } assert(threw, 'truncated preamble accepted');
    });

    await test('cab loads, connects as operator and shows the crane', async () => {
      // A token put into the address is taken out of it and not used: the page asks.
      await cab.goto(`${server.base}/?token=${OPERATOR}`);
      await cab.locator('#tokenInput').waitFor({ state: 'visible', timeout: 10000 });
      assert(!cab.url().includes('token'), `the token stayed in the address: ${cab.url()}`);
      assert(cab.url().startsWith('https://'), `the cab is not served over HTTPS: ${cab.url()}`);
      await sleep(500);
      assert(!(await cab.evaluate(() => craneassist.connected)), 'connected with a token from the address');
      // A wrong token is refused and asked for again; the right one connects.
      await cab.fill('#tokenInput', 'not-the-operator-token-0123');
      await cab.press('#tokenInput', 'Enter');
      await cab.locator('#tokenInput').waitFor({ state: 'visible', timeout: 10000 });
      await login(cab, `${server.base}/`, OPERATOR);
      await waitFor(cab, () => craneassist.connected && craneassist.welcome && craneassist.lastStatus && craneassist.skeleton && craneassist.horizon, null, 10000, 'connected with status and horizon');
      // Asked once: a reload connects without asking, the token kept in this tab's
      // sessionStorage only.
      await cab.reload();
      await waitFor(cab, () => craneassist.connected && craneassist.lastStatus, null, 10000, 'connected again after a reload');
      assert(!(await cab.locator('#tokenPrompt').isVisible()), 'asked for the token again after a reload');
      const kept = await cab.evaluate(() => ({ session: Object.values(sessionStorage), local: Object.values(localStorage) }));
      assert(kept.session.includes(OPERATOR), 'the token is not in sessionStorage');
      assert(!kept.local.some((v) => String(v).includes(OPERATOR)), 'the token was kept in localStorage');
      await waitFor(cab, () => craneassist.connected && craneassist.welcome && craneassist.lastStatus && craneassist.skeleton && craneassist.horizon, null, 10000, 'connected with status and horizon');
      const px = await viewPixels(cab, 64, 40);
      const colours = new Set();
      for (let i = 0; i < px.length; i += 4) colours.add((px[i] >> 4) * 256 + (px[i + 1] >> 4) * 16 + (px[i + 2] >> 4));
      const r = await cab.evaluate(() => {
        const w = craneassist.welcome, sk = craneassist.skeleton, h = craneassist.horizon.frames[0].points;
        // The drawn skeleton (JS forward kinematics of status.q) against the server's
        // horizon stage 0 (boom pivot, arm pivot, telescope tip, grapple centre).
        const err = Math.max(...h.map((p, i) => Math.hypot(p[0] - sk[i + 1][0], p[1] - sk[i + 1][1], p[2] - sk[i + 1][2])));
        return { role: w.role, backend: w.backend, authority: w.authority, err, frames: craneassist.framesRendered };
      });
      r.colours = colours.size;
      assert(r.role === 'operator' && r.authority, `welcome ${JSON.stringify(r)}`);
      assert(r.colours > 8, `3D view looks empty (${r.colours} colours)`);
      assert(r.err < 0.1, `drawn crane differs from the server's skeleton by ${r.err.toFixed(3)} m`);
      // The distance-field overlay: a binary edf_slice arrives and is decoded.
      await cab.tap('#sliceToggle');
      await waitFor(cab, () => craneassist.slice && craneassist.slice.shown && craneassist.slice.nx > 0, null, 8000, 'edf_slice');
      const sl = await cab.evaluate(() => craneassist.slice);
      await cab.tap('#sliceToggle');
      const stopBox = await cab.locator('#stop').boundingBox();
      assert(stopBox && stopBox.width >= 48 && stopBox.height >= 48 && stopBox.y + stopBox.height <= 800, `STOP not fully visible: ${JSON.stringify(stopBox)}`);
      return `skeleton error ${r.err.toFixed(3)} m, ${r.colours} colours, edf_slice ${sl.nx}×${sl.ny} at z ${sl.z} m`;
    });


    let goal = null;
    await test('tap + confirm sends a goal; moving → reached; crane ends at the goal', async () => {
      const g = await tapGround(cab, 4.0, 3.0);
      for (const id of ['#zUp', '#zUp', '#zDown', '#zDown', '#zDown']) await cab.tap(id);
      const z = await cab.evaluate(() => craneassist.goal.z);
      assert(Math.abs(z - 1.4) < 1e-6, `height controls: z = ${z}, expected 1.4`);
      const nAcks = await cab.evaluate(() => craneassist.acks.length);
      await cab.tap('#sendGoal');
      assert(await cab.locator('#confirmGoal').isVisible(), 'no confirm step');
      assert(await cab.evaluate((n) => craneassist.acks.length === n, nAcks), 'goal sent before confirming');
      await cab.tap('#confirmGoal');
      await waitFor(cab, (n) => craneassist.acks.slice(n).some((a) => a.command === 'goal'), nAcks, 5000, 'goal ack');
      const ack = await cab.evaluate((n) => craneassist.acks.slice(n).find((a) => a.command === 'goal'), nAcks);
      assert(ack.ok, `goal refused: ${JSON.stringify(ack)}`);
      goal = await cab.evaluate(() => craneassist.sentGoal);
      const tMove = Date.now();
      await waitMoving(cab);
      assert((await state(cab)).banner.toLowerCase().includes('moving'), 'banner does not say moving');
      await waitFor(cab, () => (craneassist.lastStatus.progress || 0) > 0.35 && craneassist.reference, null, 30000, 'progress');
      await cab.screenshot({ path: path.join(SHOTS, 'cab_day.png') });
      // The status that says reached, and what the page drew for it.
      const r = await (await waitFor(cab, () => craneassist.state === 'reached' && { g: craneassist.lastStatus.gripper, sk: craneassist.skeleton[4], banner: craneassist.bannerText }, null, 45000, 'state reached')).jsonValue();
      const err = Math.hypot(r.g.x - goal.x, r.g.y - goal.y, r.g.z - goal.z);
      const drawn = Math.hypot(r.sk[0] - goal.x, r.sk[1] - goal.y, r.sk[2] - goal.z);
      assert(r.banner.toLowerCase().includes('reached'), `banner: ${r.banner}`);
      assert(err <= 0.1, `gripper ${JSON.stringify(r.g)} is ${err.toFixed(3)} m from goal ${JSON.stringify(goal)}`);
      assert(drawn <= 0.1, `drawn gripper ${drawn.toFixed(3)} m from the goal`);
      const tReached = (Date.now() - tMove) / 1000;
      await sleep(2000);
      const later = await cab.evaluate(() => ({ g: craneassist.lastStatus.gripper, st: craneassist.state }));
      const err2 = Math.hypot(later.g.x - goal.x, later.g.y - goal.y, later.g.z - goal.z);
      return `goal (${g.x}, ${g.y}, 1.4), error ${err.toFixed(3)} m when reached (${tReached.toFixed(1)} s), ${err2.toFixed(3)} m 2 s later (${later.st})`;
    });

    await test('STOP during a move → stopped, operator_stop in words', async () => {
      await sendGoal(cab, 6.5, -1.0);
      await waitMoving(cab);
      await sleep(1200);
      await cab.tap('#theme');
      await sleep(300);
      await cab.screenshot({ path: path.join(SHOTS, 'cab_night.png') });
      await cab.tap('#theme');
      await cab.tap('#stop');
      await waitFor(cab, () => craneassist.state === 'stopped' && craneassist.stopReason && craneassist.stopReason.code === 'operator_stop', null, 8000, 'stopped with operator_stop');
      const s = await state(cab);
      assert(s.stop.text && s.banner.includes(s.stop.text), `banner "${s.banner}" lacks the stop text "${s.stop.text}"`);
      return `banner: ${s.banner}`;
    });

    await test('obstacle on the path → horizon bends or blocked_by_obstacle', async () => {
      // A long move (slewing round), then a box on the path ahead of the gripper.
      const goal2 = await sendGoal(cab, 1.5, -5.5);
      await waitMoving(cab);
      await waitFor(cab, () => craneassist.reference && craneassist.lastStatus.progress > 0.08, null, 20000, 'progress');
      const before = await cab.evaluate(() => ({ ref: craneassist.reference.frames.map((f) => f.points[f.points.length - 1]), plan: craneassist.reference.plan_id }));
      // Baseline: how far the horizon strays from the reference without the obstacle.
      let baseline = 0;
      for (let i = 0; i < 4; i++) {
        const h = await cab.evaluate(() => craneassist.horizon.frames.map((f) => f.points[f.points.length - 1]));
        baseline = Math.max(baseline, ...h.map((p) => distToPolyline(p, before.ref)));
        await sleep(100);
      }
      const nObst = (await cab.evaluate(() => craneassist.obstacles.length));
      await cab.tap('#boxOnPath');
      await waitFor(cab, (n) => craneassist.obstacles.length > n, nObst, 5000, 'obstacle added');
      const box = (await cab.evaluate(() => craneassist.obstacles)).pop();
      const refIn = Math.min(...before.ref.map((p) => boxDistance(p, box)));
      assert(refIn < 0.05, `the box ${JSON.stringify(box)} is not on the reference (${refIn.toFixed(2)} m away)`);
      assert(Math.hypot(box.center[0] - goal2.x, box.center[1] - goal2.y) > 0.9, 'the box sits on the goal');
      if (process.env.WEB_TEST_DEBUG) log('box', JSON.stringify(box), 'baseline', baseline.toFixed(2));
      const deadline = Date.now() + 20000;
      let maxDev = 0, outcome = null, last = null, gripperClear = Infinity, passedBox = false;
      while (Date.now() < deadline && !outcome) {
        const s = await cab.evaluate(() => ({ st: craneassist.state, stop: craneassist.stopReason, banner: craneassist.bannerText, h: craneassist.horizon.frames.map((f) => f.points[f.points.length - 1]), plan: craneassist.reference && craneassist.reference.plan_id, g: craneassist.lastStatus.gripper }));
        if (s.stop && s.stop.code === 'blocked_by_obstacle') {
          assert(s.banner.includes(s.stop.text), `banner lacks blocked text: ${s.banner}`);
          outcome = `blocked_by_obstacle shown: ${s.banner}`;
          break;
        }
        const dev = Math.max(...s.h.map((p) => distToPolyline(p, before.ref)));
        const clear = Math.min(...s.h.map((p) => boxDistance(p, box)));
        // Near the box (within 1.2 m of it, horizontally): how far the horizon is from the
        // old reference there. The reference runs through the box.
        const near = s.h.filter((p) => Math.hypot(p[0] - box.center[0], p[1] - box.center[1]) < 1.2);
        const devNear = near.length ? Math.max(...near.map((p) => distToPolyline(p, before.ref))) : 0;
        gripperClear = Math.min(gripperClear, boxDistance([s.g.x, s.g.y, s.g.z], box));
        passedBox = passedBox || Math.hypot(s.g.x - box.center[0], s.g.y - box.center[1]) < 1.2;
        maxDev = Math.max(maxDev, dev);
        if (near.length && devNear > 0.2 && clear > 0.1) outcome = `near the box the horizon runs ${devNear.toFixed(2)} m off the old reference, ${clear.toFixed(2)} m from the box${s.plan !== before.plan ? ', replanned' : ''}`;
        last = { state: s.st, stop: s.stop && s.stop.code, dev: +dev.toFixed(2), devNear: +devNear.toFixed(2), clear: +clear.toFixed(2), gripperClear: +gripperClear.toFixed(2), plan: s.plan };
        if (process.env.WEB_TEST_DEBUG) log(`obstacle: ${s.st} ${s.stop ? s.stop.code : ''} dev ${dev.toFixed(2)} clear ${clear.toFixed(2)} plan ${s.plan}`);
        // Bent: the predicted path leaves the old reference and keeps out of the box.
        if (!outcome && dev > baseline + 0.25 && clear > 0.1) outcome = `horizon left the old reference by ${dev.toFixed(2)} m (baseline ${baseline.toFixed(2)} m), ${clear.toFixed(2)} m from the box${s.plan !== before.plan ? ', replanned' : ''}`;
        // Reached past the box without the grapple centre touching it, while the reference
        // ran through it: the predicted path went round.
        if (!outcome && s.st === 'reached' && passedBox && gripperClear > 0.1) outcome = `went round the box (grapple centre ≥ ${gripperClear.toFixed(2)} m from it) and reached the goal`;
        if ((s.st === 'reached' || s.st === 'stopped') && !outcome) break;
        await sleep(100);
      }
      assert(outcome, `neither bent nor blocked (max horizon deviation ${maxDev.toFixed(2)} m, baseline ${baseline.toFixed(2)} m, box ${JSON.stringify(box)}, last sample ${JSON.stringify(last)})`);
      return outcome;
    });

    await test('dashboard: plots update, event list, no command controls, injected command refused', async () => {
      // Opened only now (two software-rendered pages would share the CPU with the server);
      // the cab's commands below give its event list something to show.
      await login(dash, `${server.base}/dashboard`, VIEWER);
      await waitFor(dash, () => craneassist.connected && craneassist.lastStatus, null, 10000, 'dashboard connected');
      for (let i = 0; i < 5 && (await cab.locator('#obstacleList button').count()) > 0; i++) { await cab.locator('#obstacleList button').first().tap(); await sleep(300); }
      await cab.tap('#theme');
      await cab.tap('#stop');
      await cab.tap('#theme');
      await waitFor(dash, () => craneassist.plotPoints > 20, null, 10000, 'dashboard plot data');
      const a = await dash.evaluate(() => ({ n: craneassist.plotPoints, u: craneassist.plotUpdates, r: craneassist.plotRange }));
      await sleep(1500);
      const b = await dash.evaluate(() => ({ n: craneassist.plotPoints, u: craneassist.plotUpdates, r: craneassist.plotRange, ev: craneassist.events, canvases: document.querySelectorAll('.plot canvas').length }));
      assert(b.canvases >= 3, `${b.canvases} plot canvases`);
      assert(b.u > a.u && b.r[1] > a.r[1], `plots do not update: ${JSON.stringify([a, b])}`);
      const serverEvents = b.ev.filter((e) => Number.isFinite(e.time));
      assert(serverEvents.some((e) => e.kind === 'command' && /stop/i.test(e.text)), `no stop command in the event list: ${JSON.stringify(serverEvents.slice(0, 5))}`);
      const listed = await dash.locator('#events li').count();
      assert(listed >= serverEvents.length && listed > 0, 'events not listed on the page');
      const buttons = await dash.locator('button:visible, input[type=button]:visible, [role=button]:visible').allTextContents();
      const bad = buttons.filter((t) => /stop|goal|send|confirm|resume|mode|auto|manual|assist|claim|release|pull|box|obstacle|disturb/i.test(t));
      assert(bad.length === 0, `command controls on the dashboard: ${bad.join(', ')}`);
      const ack = await dash.evaluate(() => craneassist.send({ type: 'stop', id: 'dash-inject-1' }));
      assert(ack && ack.id === 'dash-inject-1' && ack.ok === false && ack.error.code === 'forbidden', `injected stop: ${JSON.stringify(ack)}`);
      const ack2 = await dash.evaluate(() => craneassist.send({ type: 'goal', id: 'dash-inject-2', pose: { x: 3, y: 3, z: 1, yaw: 0 } }));
      assert(ack2 && ack2.ok === false && ack2.error.code === 'forbidden', `injected goal: ${JSON.stringify(ack2)}`);
      await sleep(300);
      assert(await dash.evaluate(() => craneassist.connected), 'dashboard lost its connection after the refusal');
      // The list starts with the black box's history: what happened before the page connected.
      const h = await dash.evaluate(() => ({ history: craneassist.history, past: craneassist.events.filter((e) => e.past) }));
      assert(h.history && h.history.events > 0 && !h.history.error, `no history from the black box: ${JSON.stringify(h.history)}`);
      assert(h.past.some((e) => e.kind === 'service' && /started/.test(e.text)), `the service's start is not in the history: ${JSON.stringify(h.past.slice(-3))}`);
      assert(h.past.some((e) => e.kind === 'plan'), `the cab's plans from before the dashboard opened are not in its history: ${JSON.stringify(h.past.slice(0, 5))}`);
      assert(h.past.every((e) => e.this_run), 'events of another run in a fresh black box');
      const pastShown = await dash.locator('#events li.past').count();
      assert(pastShown === h.past.length, `${pastShown} history rows shown for ${h.past.length} events`);
      await dash.screenshot({ path: path.join(SHOTS, 'dashboard.png') });
      // After a reload, what came live before is history: the stop tapped above is there once.
      const newestPast = Math.max(...h.past.map((e) => e.utc));
      await dash.reload();
      await waitFor(dash, () => craneassist.connected && craneassist.history, null, 10000, 'dashboard history after a reload');
      const again = await dash.evaluate(() => craneassist.events.filter((e) => e.past));
      const stops = again.filter((e) => e.utc > newestPast && e.kind === 'command' && /^Stop from/.test(e.text));
      assert(stops.length === 1, `the stop seen live before the reload is ${stops.length} times in the history after it: ${JSON.stringify(again.slice(0, 6))}`);
      return `${b.n} plot points, ${serverEvents.length} server events, ${h.past.length} from the black box, buttons: ${buttons.join(' | ')}`;
    });

    await test('assist mode: the on-screen joystick slews the crane; let go, it holds without joystick_lost', async () => {
      // The screenshot mid-move stalls the page's main thread (SwiftShader; seen: over 0.25 s):
      // the connection's Worker keeps the stick's stream going through it (cab.js); before
      // it did, that stall alone stopped the crane with joystick_lost.
      try {
      await cab.tap('#modes button[data-mode="assist"]');
      await waitFor(cab, () => craneassist.lastStatus.mode === 'assist', null, 3000, 'mode assist');
      if (['stopped', 'stopping'].includes(await cab.evaluate(() => craneassist.state))) {
        await cab.tap('#resume');
        await waitFor(cab, () => !['stopped', 'stopping'].includes(craneassist.state), null, 5000, 'resumed');
      }
      const q0 = await cab.evaluate(() => craneassist.lastStatus.q[0]);
      await cab.evaluate(() => { const i = document.getElementById('joy0'); i.value = '0.6'; i.dispatchEvent(new Event('input')); });
      await waitFor(cab, () => craneassist.state === 'moving' && craneassist.joystick.sending, null, 3000, 'moving on the stick');
      await sleep(2500);
      const s = await cab.evaluate(() => ({ q: craneassist.lastStatus.q[0], qd: craneassist.lastStatus.qd[0], st: craneassist.state, mode: craneassist.lastStatus.mode, label: document.getElementById('joyLabel0').textContent }));
      assert(s.st === 'moving' && s.mode === 'assist', `status ${JSON.stringify(s)}`);
      assert(s.q - q0 > 0.1 && s.qd > 0.05, `the slew hardly moved: ${JSON.stringify({ q0, ...s })}`);
      await cab.evaluate(() => document.getElementById('joystick').scrollIntoView({ block: 'center' }));
      await cab.screenshot({ path: path.join(SHOTS, 'cab_joystick.png') });
      await sleep(300);
      assert(await cab.evaluate(() => craneassist.state === 'moving' && !craneassist.stopReason), 'the screenshot\'s stall stopped the crane');
      await cab.evaluate(() => document.getElementById('joy0').dispatchEvent(new Event('pointerup')));
      assert(await cab.evaluate(() => document.getElementById('joy0').value === '0' && craneassist.joystick.axes[0] === 0), 'the stick did not spring back');
      await waitFor(cab, () => craneassist.state === 'idle', null, 8000, 'idle after letting go');
      await sleep(1000);
      const after = await cab.evaluate(() => ({ st: craneassist.state, stop: craneassist.stopReason, sending: craneassist.joystick.sending }));
      assert(after.st === 'idle' && !after.stop && !after.sending, `after letting go: ${JSON.stringify(after)}`);
      return `slewed ${(s.q - q0).toFixed(2)} rad in 2.5 s at ${s.qd.toFixed(2)} rad/s on a 0.6 stick; idle after letting go`;
      } finally {
        // Back to auto for the next test, also when this one failed.
        await cab.evaluate(() => document.getElementById('joy0').dispatchEvent(new Event('pointerup'))).catch(() => {});
        await cab.tap('#modes button[data-mode="auto"]').catch(() => {});
        await waitFor(cab, () => craneassist.lastStatus.mode === 'auto', null, 3000, 'mode auto').catch(() => {});
      }
    });

    await test('killing the server mid-move → lost connection shown within 1 s', async () => {
      await dash.close();
      await sendGoal(cab, 3.5, -3.0);
      await waitMoving(cab, 20000);
      await sleep(800);
      const killedAt = Date.now();
      server.proc.kill('SIGKILL');
      await waitFor(cab, () => !craneassist.connected && /not connected — crane stopping/i.test(craneassist.bannerText), null, 3000, 'lost connection shown');
      const dt = Date.now() - killedAt;
      const s = await state(cab);
      await cab.screenshot({ path: path.join(SHOTS, 'cab_lost.png') });
      assert(dt <= 1000, `took ${dt} ms`);
      return `${dt} ms, banner: ${s.banner}`;
    });

    await test('observed space: the distance map shows unobserved space; a goal in a shadow is not gone to and the banner says why in words', async () => {
      // A second service whose map knows what has been seen (policy not_known_free), after the
      // first has gone (two services' real-time threads on two cores starve the browser), in
      // a yard with a wall 4.5 m high in the sensors' view.
      // The space behind the wall is its shadow: no sensor on the column can see it.
      const pdir = fs.mkdtempSync(path.join(os.tmpdir(), 'craneassist-nkf-'));
      const wallAngle = 0.45;
      const scene = { ground_z: 0.0, boxes: [{ center: [4.5 * Math.cos(wallAngle), 4.5 * Math.sin(wallAngle), 2.25], size: [0.4, 3.0, 4.5], yaw: wallAngle }] };
      const sceneFile = path.join(pdir, 'wall.json');
      fs.writeFileSync(sceneFile, JSON.stringify(scene));
      const pc = JSON.parse(fs.readFileSync(path.join(REPO, 'deploy/config/perception.json'), 'utf8'));
      pc.unknown.policy = 'not_known_free';
      const pfile = path.join(pdir, 'perception.json');
      fs.writeFileSync(pfile, JSON.stringify(pc));
      const server2 = await startServer(pdir, pfile, sceneFile);
      const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 }, hasTouch: true });
      const page = await ctx.newPage();
      page.on('pageerror', (e) => consoleErrors.push(`cab (observed space): ${e.message}`));
      try {
        await login(page, `${server2.base}/`, OPERATOR);
        await waitFor(page, () => craneassist.connected && craneassist.lastStatus && craneassist.skeleton, null, 10000, 'connected');
        await sleep(1500);  // the sensors map the yard
        await page.tap('#sliceToggle');
        await waitFor(page, () => craneassist.slice && craneassist.slice.shown && craneassist.slice.unobserved !== null, null, 8000, 'edf_slice with its unobserved plane');
        const low = await page.evaluate(() => craneassist.slice);
        // Up to 6 m: there too, behind the crane and the wall, most of the reach is unobserved.
        for (let i = 0; i < 10; i++) await page.tap('#sliceUp');
        await waitFor(page, () => craneassist.slice && Math.abs(craneassist.slice.z - 6.0) < 0.11 && craneassist.slice.unobserved > 0, null, 8000, 'slice at 6 m');
        const high = await page.evaluate(() => craneassist.slice);
        assert(high.unobserved > 2000 && low.unobserved > 2000, `unobserved cells: ${low.unobserved} at ${low.z} m, ${high.unobserved} at ${high.z} m`);
        // The layer's colour is drawn: count its pixels in the view from above.
        await page.tap('#topView').catch(() => {});
        await sleep(500);
        const px = await viewPixels(page, 160, 100);
        let teal = 0;
        for (let i = 0; i < px.length; i += 4) if (px[i + 1] > px[i] + 40 && px[i + 2] > px[i] + 40 && Math.abs(px[i + 1] - px[i + 2]) < 40) teal++;
        await page.screenshot({ path: path.join(SHOTS, 'cab_unobserved.png') });
        assert(teal > 200, `the unobserved layer is not drawn (${teal} teal pixels of 16000)`);
        // A goal in the wall's shadow: the crane does not go there, and the banner says why.
        await tapGround(page, 6.5 * Math.cos(wallAngle), 6.5 * Math.sin(wallAngle));
        const nAcks = await page.evaluate(() => craneassist.acks.length);
        await page.tap('#sendGoal');
        await page.tap('#confirmGoal');
        await waitFor(page, (n) => craneassist.acks.slice(n).some((a) => a.command === 'goal'), nAcks, 5000, 'goal ack');
        const ack = await page.evaluate((n) => craneassist.acks.slice(n).find((a) => a.command === 'goal'), nAcks);
        assert(ack.ok, `goal refused: ${JSON.stringify(ack)}`);
        // Which code depends on what the map holds when the goal arrives: with the wall's top
        // seen, the arm at the goal configuration stands in the wall itself
        // (no_collision_free_path); before, the gripper stands in the shadow
        // (unobserved_space). Either way the crane does not go, and the banner says why in
        // the words of that code.
        const words = { unobserved_space: /no sensor has seen/i, no_collision_free_path: /no collision-free path/i };
        await waitFor(page, () => craneassist.state === 'stopped' && craneassist.stopReason &&
                        ['unobserved_space', 'no_collision_free_path'].includes(craneassist.stopReason.code), null, 45000, 'stopped, not gone into the shadow');
        const s = await state(page);
        assert(s.stop.text && s.banner.includes(s.stop.text) && words[s.stop.code].test(s.banner), `banner "${s.banner}"`);
        await page.screenshot({ path: path.join(SHOTS, 'cab_unobserved_stop.png') });
        return `unobserved cells ${low.unobserved} at z ${low.z.toFixed(2)} m, ${high.unobserved} at ${high.z.toFixed(2)} m; ${teal} layer pixels; banner: ${s.banner}`;
      } finally {
        await ctx.close().catch(() => {});
        stopServer(server2);
        fs.rmSync(pdir, { recursive: true, force: true });
      }
    });
  } finally {
    if (cabPage) heartbeat = await cabPage.evaluate(() => craneassist.heartbeat).catch(() => null);
    if (browser) await browser.close().catch(() => {});
    stopServer(server);
    if (results.some((r) => !r.ok) && server) {
      console.log('--- server log (tail) ---\n' + fs.readFileSync(server.logFile, 'utf8').split('\n').slice(-40).join('\n'));
      if (consoleErrors.length) console.log('--- page errors ---\n' + consoleErrors.slice(0, 20).join('\n'));
    }
    if (!args.includes('--keep')) fs.rmSync(dir, { recursive: true, force: true });
  }
  if (heartbeat) log(`cab heartbeats: ${JSON.stringify(heartbeat)}`);
  // The fleet page against 20 simulated cranes on one mosquitto (fleet_test.mjs), after the
  // tests above have stopped their servers and their browser.
  await runFleetTests({ bin: BIN, test, log, keep: args.includes('--keep') });
  const failed = results.filter((r) => !r.ok);
  log(`${results.length - failed.length}/${results.length} passed in ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${path.relative(process.cwd(), SHOTS) || SHOTS}`);
  return failed.length === 0 && results.length === 9 + FLEET_TEST_COUNT ? 0 : 1;
}

main().then((code) => process.exit(code), (e) => { console.error(e); process.exit(1); });
