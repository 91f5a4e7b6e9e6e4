// Browser test of the fleet page (/fleet): one Debian mosquitto (a plain MQTT listener and a
// WebSocket listener on 127.0.0.1, persistence on, a password file and the contract's ACL),
// FLEET_TEST_CRANES (20) `craneassist serve --sim --fleet ... --crane-id crane-NN`
// processes on the light configuration of tests/data/fleet/, and the page in headless
// Chromium. Called at the end of run.mjs; alone: node web/test/fleet_test.mjs [--bin PATH] [--keep].
// Screenshots go to artifacts/screenshots/ (fleet.png, fleet_broker_down.png, fleet_dashboard.png).
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const HERE = path.dirname(fileURLToPath(import.meta.url));
const REPO = path.resolve(HERE, '../..');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const DIST = path.join(REPO, 'web/dist');
const SHOTS = path.join(REPO, 'artifacts/screenshots');
const LIGHT = path.join(REPO, 'tests/data/fleet/server.json');
const OPERATOR = 'cab-operator-token-change-me', VIEWER = 'remote-viewer-token-change-me';
const N = Number(process.env.FLEET_TEST_CRANES || 20);
const PORT_MIN = Number(process.env.FLEET_TEST_PORT_MIN || 18300), PORT_MAX = Number(process.env.FLEET_TEST_PORT_MAX || 18399);
const CRANE_NICE = Number(process.env.FLEET_TEST_NICE ?? 10);
export const FLEET_TEST_COUNT = 6;

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
function assert(cond, msg) { if (!cond) throw new Error(msg); }
const id2 = (i) => `crane-${String(i).padStart(2, '0')}`;

function portFree(port) {
  return new Promise((resolve) => {
    const s = net.createServer();
    s.once('error', () => resolve(false));
    s.listen(port, '127.0.0.1', () => s.close(() => resolve(true)));
  });
}
async function freePorts(k) {
  const span = PORT_MAX - PORT_MIN + 1, start = Math.floor(Math.random() * span), out = [];
  for (let j = 0; j < span && out.length < k; j++) { const p = PORT_MIN + ((start + j) % span); if (await portFree(p)) out.push(p); }
  assert(out.length === k, `no ${k} free ports in ${PORT_MIN}-${PORT_MAX}`);
  return out;
}
function tcpOpen(port) {
  return new Promise((resolve) => {
    const s = net.connect(port, '127.0.0.1');
    s.once('connect', () => { s.destroy(); resolve(true); });
    s.once('error', () => resolve(false));
  });
}
const exited = (proc) => proc.exitCode !== null || proc.signalCode !== null;
function waitExit(proc, ms) {
  if (exited(proc)) return Promise.resolve(true);
  return new Promise((resolve) => { const t = setTimeout(() => resolve(false), ms); proc.once('exit', () => { clearTimeout(t); resolve(true); }); });
}
// CPU seconds (user + system) of these processes, from /proc.
function cpuSeconds(pids) {
  const tick = 100;  // USER_HZ on Linux
  let t = 0;
  for (const pid of pids) {
    try { const f = fs.readFileSync(`/proc/${pid}/stat`, 'utf8').split(') ')[1].split(' '); t += (Number(f[11]) + Number(f[12])) / tick; } catch { /* gone */ }
  }
  return t;
}

// --- the broker ----------------------------------------------------------------------------
function writeBroker(dir, mqttPort, wsPort, users) {
  const pw = path.join(dir, 'passwd');
  let first = true;
  for (const [u, p] of Object.entries(users)) {
    execFileSync('mosquitto_passwd', first ? ['-c', '-b', pw, u, p] : ['-b', pw, u, p], { stdio: 'ignore' });
    first = false;
  }
  // The contract's ACL: each crane writes its own topics only and reads nothing; the
  // fleet page's user reads everything.
  fs.writeFileSync(path.join(dir, 'acl'), 'user fleet\ntopic read craneassist/#\n\npattern write craneassist/%u/#\n');
  fs.mkdirSync(path.join(dir, 'mq'), { recursive: true });
  const conf = path.join(dir, 'mosquitto.conf');
  fs.writeFileSync(conf, [
    // Run as root, mosquitto would switch to the user "mosquitto", who cannot write here.
    `user ${os.userInfo().username}`, 'per_listener_settings false', 'allow_anonymous false', `password_file ${pw}`, `acl_file ${path.join(dir, 'acl')}`,
    'persistence true', `persistence_location ${path.join(dir, 'mq')}/`, 'autosave_interval 1',
    'max_queued_messages 2000', 'persistent_client_expiration 1h',
    `log_dest file ${path.join(dir, 'mosquitto.log')}`, 'log_type error', 'log_type warning', 'log_type notice', 'log_type information', 'connection_messages true',
    `listener ${mqttPort} 127.0.0.1`, 'protocol mqtt', `listener ${wsPort} 127.0.0.1`, 'protocol websockets', '',
  ].join('\n'));
  return conf;
}
async function startBroker(conf, mqttPort, wsPort) {
  const proc = spawn('mosquitto', ['-c', conf], { stdio: 'ignore' });
  for (let i = 0; i < 100 && !((await tcpOpen(mqttPort)) && (await tcpOpen(wsPort))); i++) {
    assert(!exited(proc), `mosquitto exited with ${proc.exitCode}`);
    await sleep(50);
  }
  return proc;
}

// --- the cranes ---------------------------------------------------------------------------
// tests/data/fleet/server.json with absolute paths, fleet on (host, port and id come as
// flags too, as an operator would give them), its own password file.
function writeCraneConfig(dir, id, passwordFile) {
  const base = path.dirname(LIGHT);
  const c = JSON.parse(fs.readFileSync(LIGHT, 'utf8'));
  const abs = (p) => (path.isAbsolute(p) ? p : path.resolve(base, p));
  c.web_root = DIST;
  for (const k of ['crane', 'mpc', 'navigator', 'perception']) c.backend[k] = abs(c.backend[k]);
  c.backend.sim.scene = abs(c.backend.sim.scene);
  c.backend.crane_io.can_config = abs(c.backend.crane_io.can_config);
  c.fleet = { ...(c.fleet || {}), enabled: true, crane_id: id, username: '', password_file: passwordFile };
  const file = path.join(dir, `server-${id}.json`);
  fs.writeFileSync(file, JSON.stringify(c, null, 1));
  return file;
}
function startCrane(bin, dir, id, mqttPort) {
  const logFile = path.join(dir, `${id}.log`);
  const logStart = fs.existsSync(logFile) ? fs.statSync(logFile).size : 0;  // a restart appends
  const out = fs.openSync(logFile, 'a');
  // At nice 10: twenty simulations oversubscribe the cores (README); the broker, the
  // browser and whoever else works on this machine go first.
  const proc = spawn('nice', ['-n', String(CRANE_NICE), bin, 'serve', '--config', path.join(dir, `server-${id}.json`), '--sim', '--port', '0', '--blackbox', path.join(dir, `${id}.db`),
    '--fleet', `127.0.0.1:${mqttPort}`, '--crane-id', id, '--log-level', 'info'], { stdio: ['ignore', out, out] });
  fs.closeSync(out);
  return { id, proc, logFile, logStart, port: null, base: null };
}
async function craneUp(c, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  while (Date.now() < deadline) {
    assert(!exited(c.proc), `${c.id} exited with ${c.proc.exitCode}: ${fs.readFileSync(c.logFile, 'utf8').slice(-1500)}`);
    const m = /listening on 127\.0\.0\.1:(\d+)/.exec(fs.readFileSync(c.logFile).subarray(c.logStart).toString('utf8'));
    if (m) {
      c.port = Number(m[1]); c.base = `http://127.0.0.1:${c.port}`;
      try { if ((await fetch(`${c.base}/health`)).ok) return c; } catch { /* not yet */ }
    }
    await sleep(100);
  }
  throw new Error(`${c.id} did not come up in ${timeoutMs} ms`);
}

// An operator session on a crane's WebSocket API, from a page on the crane's own origin
// (its /health): hello with the operator token, heartbeats every 0.1 s, commands with ids.
async function operator(ctx, crane) {
  const page = await ctx.newPage();
  await page.goto(`${crane.base}/health`);
  await page.evaluate(async (token) => {
    const ws = new WebSocket(location.origin.replace(/^http/, 'ws') + '/ws');
    const d = { ws, acks: {}, events: [], welcome: null, n: 0 };
    window.drv = d;
    ws.onmessage = (e) => {
      if (typeof e.data !== 'string') return;
      const m = JSON.parse(e.data);
      if (m.type === 'welcome') d.welcome = m; else if (m.type === 'ack') d.acks[m.id] = m; else if (m.type === 'event') d.events.push(m); else if (m.type === 'status') d.status = m;
    };
    await new Promise((res, rej) => { ws.onopen = res; ws.onerror = () => rej(new Error('socket error')); });
    ws.send(JSON.stringify({ type: 'hello', role: 'operator', token, client: 'fleet-test', protocol: 1 }));
    for (let i = 0; i < 100 && !d.welcome; i++) await new Promise((r) => setTimeout(r, 50));
    if (!d.welcome) throw new Error('no welcome');
    d.hb = setInterval(() => ws.readyState === 1 && ws.send('{"type":"heartbeat"}'), 100);
  }, OPERATOR);
  // Sends a command; resolves with the page's clock at the send and the ack.
  const send = (cmd) => page.evaluate(async (cmd) => {
    const d = window.drv, id = `ft-${++d.n}`;
    const at = Date.now();
    d.ws.send(JSON.stringify({ ...cmd, id }));
    for (let i = 0; i < 100 && !d.acks[id]; i++) await new Promise((r) => setTimeout(r, 20));
    return { at, ack: d.acks[id] || null };
  }, cmd);
  return { page, send, welcome: await page.evaluate(() => window.drv.welcome) };
}

// Waits in the fleet page until fn(arg) holds; resolves with the page's clock then.
async function pageTime(page, fn, arg, timeout, what) {
  try {
    const h = await page.waitForFunction(fn, arg, { timeout, polling: 50 });
    await h.dispose();
    return await page.evaluate(() => Date.now());
  } catch (e) {
    const s = await page.evaluate(() => ({ conn: craneassist.connState, cranes: craneassist.cranes.map((c) => `${c.id}:${c.link}/${c.state}/${c.mode}`).join(' ') })).catch(() => ({}));
    throw new Error(`${what}: not within ${timeout} ms (page: ${JSON.stringify(s)})`);
  }
}
const rowIs = (id, attr, value) => `document.querySelector('#fleetRows tr[data-crane="${id}"]')?.dataset.${attr} === ${JSON.stringify(value)}`;

export async function runFleetTests({ bin, test, log, keep = false }) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'craneassist-fleet-'));
  const cranes = [];
  let broker = null, browser = null, brokerConf = null, mqttPort = 0, wsPort = 0, fleetPw = '', page = null, ctx = null, drv = null;
  const figures = {};
  const stopAll = async () => {
    for (const c of cranes) if (!exited(c.proc)) c.proc.kill('SIGTERM');
    await Promise.all(cranes.map((c) => waitExit(c.proc, 20000).then((ok) => ok || c.proc.kill('SIGKILL'))));
    if (broker && !exited(broker)) { broker.kill('SIGTERM'); if (!(await waitExit(broker, 5000))) broker.kill('SIGKILL'); }
  };
  try {
    const ready = await test('fleet: mosquitto and 20 simulated cranes up, their CPU measured', async () => {
      assert(bin && fs.existsSync(bin), `craneassist binary not found: ${bin}`);
      const help = execFileSync(bin, ['serve', '--help'], { encoding: 'utf8' });
      assert(help.includes('--crane-id') && help.includes('--fleet'), `${bin} has no --fleet/--crane-id (the fleet service side is not in this build)`);
      assert(fs.existsSync(path.join(DIST, 'fleet.html')), 'web/dist/fleet.html missing: run (cd web && npx vite build)');
      [mqttPort, wsPort] = await freePorts(2);
      const rnd = () => Math.random().toString(36).slice(2, 12);
      fleetPw = `fleet-${rnd()}`;
      const users = { fleet: fleetPw };
      for (let i = 1; i <= N; i++) {
        users[id2(i)] = `pw-${rnd()}`;
        const pwFile = path.join(dir, `${id2(i)}.password`);
        fs.writeFileSync(pwFile, users[id2(i)] + '\n', { mode: 0o600 });
        writeCraneConfig(dir, id2(i), pwFile);
      }
      brokerConf = writeBroker(dir, mqttPort, wsPort, users);
      broker = await startBroker(brokerConf, mqttPort, wsPort);
      const t0 = Date.now();
      for (let i = 1; i <= N; i++) { cranes.push(startCrane(bin, dir, id2(i), mqttPort)); await sleep(100); }
      await Promise.all(cranes.map((c) => craneUp(c, 60000)));
      const upS = (Date.now() - t0) / 1000;
      await sleep(5000);  // past the start (first scans, the MPC's cold start)
      const pids = cranes.map((c) => c.proc.pid);
      const a = cpuSeconds(pids), b0 = cpuSeconds([broker.pid]), ta = Date.now();
      await sleep(10000);
      const wall = (Date.now() - ta) / 1000;
      figures.cpu = (cpuSeconds(pids) - a) / wall;
      figures.brokerCpu = (cpuSeconds([broker.pid]) - b0) / wall;
      return `${N} cranes up in ${upS.toFixed(1)} s; idle CPU over ${wall.toFixed(0)} s: the ${N} cranes ${figures.cpu.toFixed(2)} cores (${(figures.cpu / N).toFixed(3)} each), mosquitto ${figures.brokerCpu.toFixed(3)}; MQTT :${mqttPort}, WebSocket :${wsPort}`;
    });
    if (!ready) return;
    fs.mkdirSync(SHOTS, { recursive: true });
    browser = await chromium.launch({ executablePath: CHROMIUM, args: ['--headless', '--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking'] });
    ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    page = await ctx.newPage();
    const pageErrors = [];
    page.on('pageerror', (e) => pageErrors.push(e.message));
    const pick = (i) => cranes[Math.min(i, N - 1)];
    const [c1, cDrive, cStop] = [pick(0), pick(2), pick(N - 1)];

    await test('fleet: the page lists every crane online with state and mode', async () => {
      // Served by a crane's own service at /fleet; the credentials in the fragment (tests),
      // taken out of the address by the page.
      await page.goto(`${c1.base}/fleet?broker=ws://127.0.0.1:${wsPort}#user=fleet&pass=${fleetPw}`);
      assert(!page.url().includes(fleetPw) && !page.url().includes('#'), `the credentials stayed in the address: ${page.url()}`);
      await pageTime(page, (n) => craneassist.connected && craneassist.cranes.length === n && craneassist.cranes.every((c) => c.link === 'online' && c.state && c.mode && c.dashboard), N, 20000, `${N} cranes online`);
      const rows = await page.locator('#fleetRows tr[data-link="online"]').count();
      assert(rows === N, `${rows} rows online`);
      const m = await page.evaluate(() => ({ c: craneassist.cranes, session: craneassist.sessionPresent, id: craneassist.clientId }));
      for (const c of cranes) {
        const r = m.c.find((x) => x.id === c.id);
        assert(r && r.dashboard === `${c.base}/dashboard`, `${c.id}: dashboard ${r && r.dashboard}, expected ${c.base}/dashboard`);
      }
      assert(m.c.every((c) => c.missed === 0), `events missed: ${m.c.filter((c) => c.missed).map((c) => c.id)}`);
      assert(await page.evaluate(() => localStorage.getItem('craneassist.fleetClientId')) === m.id, 'the client id is not kept in localStorage');
      await page.screenshot({ path: path.join(SHOTS, 'fleet.png'), fullPage: true });
      return `${rows} rows online; states ${[...new Set(m.c.map((c) => c.state))].join(', ')}; modes ${[...new Set(m.c.map((c) => c.mode))].join(', ')}; client id ${m.id}`;
    });

    await test('fleet: a goal, a STOP and a mode change on one crane show within 2 s; SIGTERM → offline (shutdown)', async () => {
      // Every crane's health now (its publisher's CPU so far); again in the last test.
      figures.healthA = await page.evaluate(() => craneassist.cranes.map((c) => ({ id: c.id, h: c.health })));
      const dctx = await browser.newContext();
      drv = await operator(dctx, cDrive);
      assert(drv.welcome.authority, `the test's operator has no authority: ${JSON.stringify(drv.welcome).slice(0, 200)}`);
      const row = (cond) => new Function(`const r = document.querySelector('#fleetRows tr[data-crane="${cDrive.id}"]'); return !!r && (${cond});`);
      assert(await page.evaluate(row("r.dataset.state === 'idle' && r.dataset.mode === 'auto'")), 'the driven crane is not idle in auto');
      // A goal: idle → planning / moving.
      // (Refused with map_stale while the loaded machine keeps the map late: again, for 30 s.)
      let goal = null;
      for (let i = 0; i < 30 && !(goal && goal.ack && goal.ack.ok); i++) {
        if (goal) await sleep(1000);
        goal = await drv.send({ type: 'goal', pose: { x: 5.0, y: 2.0, z: 2.0, yaw: 0 } });
        if (goal.ack && !goal.ack.ok && goal.ack.error.code !== 'map_stale') break;
      }
      assert(goal.ack && goal.ack.ok, `goal: ${JSON.stringify(goal.ack)}`);
      figures.goal = (await pageTime(page, row("['planning', 'moving'].includes(r.dataset.state)"), null, 10000, 'planning or moving shown')) - goal.at;
      await pageTime(page, row("r.dataset.state === 'moving'"), null, 15000, 'moving shown');
      // STOP: stopped, and the last stop is the operator's.
      const stop = await drv.send({ type: 'stop' });
      assert(stop.ack && stop.ack.ok, `stop: ${JSON.stringify(stop.ack)}`);
      figures.stop = (await pageTime(page, row(`['stopping', 'stopped'].includes(r.dataset.state) && r.querySelector('.c-stop').textContent.includes('operator_stop')`), null, 10000, 'stop shown')) - stop.at;
      // A mode change.
      const mode = await drv.send({ type: 'mode', mode: 'assist' });
      assert(mode.ack && mode.ack.ok, `mode: ${JSON.stringify(mode.ack)}`);
      figures.mode = (await pageTime(page, row("r.dataset.mode === 'assist'"), null, 10000, 'mode assist shown')) - mode.at;
      const cell = await page.locator(`#fleetRows tr[data-crane="${cDrive.id}"] .c-stop`).textContent();
      assert(/operator_stop/.test(cell), `last stop cell: ${cell}`);
      // A clean shutdown: the crane says so (online false, reason shutdown).
      const killedAt = Date.now();
      cStop.proc.kill('SIGTERM');
      figures.shutdown = (await pageTime(page, (id) => { const c = craneassist.crane(id); return c.link === 'offline' && c.reason === 'shutdown'; }, cStop.id, 15000, 'offline (shutdown) shown')) - killedAt;
      assert(await waitExit(cStop.proc, 20000), `${cStop.id} did not exit`);
      const txt = await page.locator(`#fleetRows tr[data-crane="${cStop.id}"] .c-link`).textContent();
      assert(/offline.*shutdown/.test(txt), `link cell: ${txt}`);
      // Back (a new run), so that all N take part in the broker restart.
      const again = startCrane(bin, dir, cStop.id, mqttPort);
      cranes[N - 1] = again;
      await craneUp(again, 60000);
      await pageTime(page, (id) => craneassist.crane(id).link === 'online', again.id, 20000, `${again.id} online again`);
      assert(figures.goal <= 2000 && figures.stop <= 2000 && figures.mode <= 2000, `shown after: goal ${figures.goal} ms, stop ${figures.stop} ms, mode ${figures.mode} ms (target 2000)`);
      assert(figures.shutdown <= 5000, `offline (shutdown) shown after ${figures.shutdown} ms`);
      return `from the command to the page's row: goal → planning/moving ${figures.goal} ms, STOP → stopping + operator_stop ${figures.stop} ms, mode → assist ${figures.mode} ms; SIGTERM → offline (shutdown) ${figures.shutdown} ms (the service's shutdown included)`;
    });

    await test('fleet: broker restart → cranes and page back within 5 s; an event made while it was down arrives, no gap', async () => {
      const before = await page.evaluate((id) => craneassist.crane(id), cDrive.id);
      const downAt = Date.now();
      broker.kill('SIGTERM');
      assert(await waitExit(broker, 10000), 'mosquitto did not stop');
      await pageTime(page, () => craneassist.connState === 'reconnecting' && /RECONNECTING since/.test(document.getElementById('brokerConn').textContent), null, 10000, 'page shows reconnecting');
      // Made while the broker is down: the crane holds it (event_hold) and the page's
      // persistent session gets it once both are back.
      const cmd = await drv.send({ type: 'mode', mode: 'auto' });
      assert(cmd.ack && cmd.ack.ok, `mode auto: ${JSON.stringify(cmd.ack)}`);
      await sleep(3500);  // long enough for the page to call the cranes silent
      await page.screenshot({ path: path.join(SHOTS, 'fleet_broker_down.png'), fullPage: true });
      const silent = await page.evaluate(() => craneassist.cranes.filter((c) => c.link === 'offline').length);
      const restartAt = Date.now();
      broker = await startBroker(brokerConf, mqttPort, wsPort);
      const pageBack = await pageTime(page, () => craneassist.connected, null, 20000, 'page reconnected');
      const restartUtc = restartAt / 1000;
      const allBack = await pageTime(page, (t) => craneassist.cranes.every((c) => c.onlineUtc > t && c.link === 'online'), restartUtc, 30000, 'every crane online again');
      const worst = await page.evaluate((t) => craneassist.cranes.filter((c) => c.onlineUtc > t).reduce((m, c) => Math.max(m, c.onlineAt), 0), restartUtc);
      figures.pageBack = pageBack - restartAt;
      figures.cranesBack = worst - restartAt;
      // The event made while down, and every crane's run without a gap.
      await pageTime(page, ([id, t0, t1]) => craneassist.events(id).some((e) => e.kind === 'mode' && e.utc > t0 && e.utc < t1), [cDrive.id, downAt / 1000, restartUtc], 10000, 'the mode event made while the broker was down');
      await sleep(1500);
      const after = await page.evaluate((id) => ({ c: craneassist.crane(id), ev: craneassist.events(id), all: craneassist.cranes, session: craneassist.sessionPresent }), cDrive.id);
      const held = after.ev.filter((e) => e.utc > downAt / 1000 && e.utc < restartUtc);
      const seqs = after.ev.filter((e) => e.run === before.run).map((e) => e.seq);
      const first = before.lastEvent ? before.lastEvent.seq : seqs[0] - 1;
      const later = seqs.filter((s) => s > first);
      assert(later.length > 0 && later[0] === first + 1 && later.every((s, i) => i === 0 || s === later[i - 1] + 1), `seq after ${first}: ${later.join(',')}`);
      assert(after.all.every((c) => c.missed === 0), `events missed: ${after.all.filter((c) => c.missed).map((c) => `${c.id}:${c.missed}`).join(' ')}`);
      assert(after.session === true, 'the broker did not keep the page\'s session');
      assert(figures.pageBack <= 5000 && figures.cranesBack <= 5000, `page back after ${figures.pageBack} ms, every crane after ${figures.cranesBack} ms (target 5000)`);
      void allBack;
      return `${silent} cranes shown offline while the broker was down; after the restart the page reconnected in ${figures.pageBack} ms, all ${N} cranes online in ${figures.cranesBack} ms; ${held.length} events made while down arrived (${held.map((e) => `#${e.seq} ${e.kind}`).join(', ')}), seq ${first} → ${later[later.length - 1]} gapless, 0 missed fleet-wide`;
    });

    await test('fleet: a click opens the crane\'s dashboard, which connects; Enter on a row does too', async () => {
      const [cClick, cKey] = [pick(4), pick(5)];  // as they are now (one was restarted above)
      await page.evaluate(() => window.scrollTo(0, 0));
      const [popup] = await Promise.all([ctx.waitForEvent('page', { timeout: 10000 }), page.locator(`#fleetRows tr[data-crane="${cClick.id}"] td.c-state`).click()]);
      await popup.waitForLoadState('domcontentloaded');
      assert(popup.url() === `${cClick.base}/dashboard`, `opened ${popup.url()}, expected ${cClick.base}/dashboard`);
      await popup.locator('#tokenInput').waitFor({ state: 'visible', timeout: 10000 });
      await popup.fill('#tokenInput', VIEWER);
      await popup.press('#tokenInput', 'Enter');
      await popup.waitForFunction(() => window.craneassist && craneassist.connected && craneassist.lastStatus, null, { timeout: 20000, polling: 100 });
      await sleep(1000);
      await popup.screenshot({ path: path.join(SHOTS, 'fleet_dashboard.png') });
      await popup.close();
      await page.locator(`#fleetRows tr[data-crane="${cKey.id}"]`).focus();
      const [byKey] = await Promise.all([ctx.waitForEvent('page', { timeout: 10000 }), page.keyboard.press('Enter')]);
      const keyUrl = byKey.url() === 'about:blank' ? (await byKey.waitForURL(/dashboard/, { timeout: 10000 }), byKey.url()) : byKey.url();
      await byKey.close();
      assert(keyUrl === `${cKey.base}/dashboard`, `Enter opened ${keyUrl}`);
      return `click → ${cClick.base}/dashboard (connected), Enter → ${keyUrl}`;
    });

    await test('fleet: no page errors; the ages tick', async () => {
      const a = await page.locator(`#fleetRows tr[data-crane="${c1.id}"] .c-age`).textContent();
      const m = await page.evaluate(() => craneassist.cranes.map((c) => c.ageS));
      assert(m.every((x) => x !== null && x < 5), `ages ${m.map((x) => x && x.toFixed(1))}`);
      assert(/s ago/.test(a), `age cell: ${a}`);
      assert(pageErrors.length === 0, `page errors: ${pageErrors.slice(0, 5).join(' | ')}`);
      // Publishing's CPU per crane: its publisher thread (encoding + sending) from two health
      // messages of one run, tens of seconds apart.
      const healthB = await page.evaluate(() => craneassist.cranes.map((c) => ({ id: c.id, h: c.health })));
      const shares = [];
      for (const b of healthB) {
        const a = figures.healthA.find((x) => x.id === b.id);
        const ha = a && a.h, hb = b.h;
        if (!ha || !hb || !(hb.utc > ha.utc + 10) || !(hb.fleet.publisher_cpu_s >= ha.fleet.publisher_cpu_s)) continue;  // restarted, or too close
        shares.push((100 * (hb.fleet.publisher_cpu_s - ha.fleet.publisher_cpu_s)) / (hb.utc - ha.utc));
      }
      delete figures.healthA;
      assert(shares.length >= N - 1, `health with the publisher's CPU from ${shares.length} of ${N} cranes`);
      figures.publishCpuPercentMean = shares.reduce((x, y) => x + y, 0) / shares.length;
      figures.publishCpuPercentMax = Math.max(...shares);
      assert(figures.publishCpuPercentMax < 5, `a crane's publisher took ${figures.publishCpuPercentMax.toFixed(2)} % of a core`);
      return `age cell "${a}"; publishing per crane (its publisher thread, from its health) ${figures.publishCpuPercentMean.toFixed(2)} % of a core mean, ${figures.publishCpuPercentMax.toFixed(2)} % the busiest, over ${shares.length} cranes`;
    });
  } finally {
    if (browser) await browser.close().catch(() => {});
    await stopAll();
    if (!keep) fs.rmSync(dir, { recursive: true, force: true });
    else log(`fleet test files kept in ${dir}`);
  }
  log(`fleet figures: ${JSON.stringify(figures)}`);
}

// Alone: node web/test/fleet_test.mjs [--bin PATH] [--keep]
if (process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const args = process.argv.slice(2);
  const argValue = (name) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : undefined; };
  const bin = argValue('--bin') || process.env.CRANEASSIST_BIN || [path.join(REPO, process.env.BUILD_DIR || 'build', 'server/craneassist'), path.join(REPO, 'build/server/craneassist')].find((p) => fs.existsSync(p));
  const t0 = Date.now();
  const log = (...a) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1).padStart(5)} s]`, ...a);
  const results = [];
  const test = async (name, fn) => {
    const start = Date.now();
    try { const note = await fn(); results.push({ name, ok: true }); log(`PASS ${name} (${((Date.now() - start) / 1000).toFixed(1)} s)${note ? ' — ' + note : ''}`); return true; } catch (e) { results.push({ name, ok: false }); log(`FAIL ${name}: ${e.message}`); return false; }
  };
  runFleetTests({ bin, test, log, keep: args.includes('--keep') }).then(() => {
    const failed = results.filter((r) => !r.ok).length;
    log(`${results.length - failed}/${results.length} passed`);
    process.exit(failed === 0 && results.length === FLEET_TEST_COUNT ? 0 : 1);
  }, (e) => { console.error(e); process.exit(1); });
}
