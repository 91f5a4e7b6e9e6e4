// The remote dashboard: viewer role, the 3D view, 60 s plots, the event list. It offers
// no command; `window.craneassist.send()` is a debug hook that shows the server refusing.
import './style.css';
import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';
import { makeConnection, findToken, storeToken, fmt } from './protocol.js';
import { CraneView } from './view3d.js';
import { initTheme, renderBanner, EventList, promptToken, askAgain } from './common.js';

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = 'craneassist.viewerToken';
const WINDOW_S = 60;

const app = { connState: 'connecting', connReason: '', welcome: null, lastStatus: null, horizon: null, reference: null, lastAck: null, acks: [], plotUpdates: 0 };
const theme = initTheme($('theme'));
const view = new CraneView($('view'));
const events = new EventList($('events'), 300);
const HISTORY_LIMIT = 200;
$('topView').onclick = () => { view.setTopView(!view.topView); $('topView').classList.toggle('on', view.topView); };

// Ring of the last 60 s: t, sway pitch, sway roll (deg), clearance boom/arm/gripper, solve_ms.
const series = { t: [], sp: [], sr: [], cb: [], ca: [], cg: [], solve: [] };
function push(s) {
  series.t.push(s.time);
  series.sp.push((s.sway_angles[0] * 180) / Math.PI);
  series.sr.push((s.sway_angles[1] * 180) / Math.PI);
  series.cb.push(s.clearance[0]); series.ca.push(s.clearance[1]); series.cg.push(s.clearance[2]);
  series.solve.push(s.solve_ms);
  while (series.t.length && series.t[0] < s.time - WINDOW_S) for (const k of Object.keys(series)) series[k].shift();
}

function plotColors() {
  const night = theme.theme === 'night';
  return { axis: night ? '#dddddd' : '#111111', grid: night ? '#333b44' : '#d0d5da' };
}
function makePlot(el, names, colors) {
  const c = plotColors();
  const width = Math.max(300, el.clientWidth || 520);
  const axis = { stroke: c.axis, grid: { stroke: c.grid, width: 1 }, ticks: { stroke: c.grid } };
  return new uPlot({
    width, height: 140,
    scales: { x: { time: false, range: [-WINDOW_S, 0] } },
    axes: [{ ...axis, incrs: [5, 10, 15, 30, 60], values: (u, v) => v.map((x) => `${x.toFixed(0)} s`) }, { ...axis, size: 50 }],
    series: [{ label: 't' }, ...names.map((n, i) => ({ label: n, stroke: colors[i], width: 2, value: (u, v) => fmt(v, 2) }))],
    legend: { show: true },
  }, [[], ...names.map(() => [])], el);
}
let plots = null;
function buildPlots() {
  for (const id of ['plotSway', 'plotClearance', 'plotSolve']) $(id).innerHTML = '';
  plots = {
    sway: makePlot($('plotSway'), ['pitch', 'roll'], ['#0047d6', '#d0006f']),
    clearance: makePlot($('plotClearance'), ['boom', 'arm', 'gripper'], ['#e08a00', '#00702e', '#7a3db8']),
    solve: makePlot($('plotSolve'), ['solve_ms'], ['#c00018']),
  };
  updatePlots();
}
function updatePlots() {
  if (!plots) return;
  // x: seconds before the latest status.
  const now = series.t.length ? series.t[series.t.length - 1] : 0;
  const x = series.t.map((t) => t - now);
  plots.sway.setData([x, series.sp, series.sr]);
  plots.clearance.setData([x, series.cb, series.ca, series.cg]);
  plots.solve.setData([x, series.solve]);
  app.plotUpdates += 1;
}
theme.onChange((t) => { view.setTheme(t); if (plots) buildPlots(); });
setInterval(updatePlots, 500);

let conn = null;
window.craneassist = Object.freeze({
  get state() { return app.connState === 'connected' ? (app.lastStatus ? app.lastStatus.state : null) : 'not_connected'; },
  get stopReason() { return app.lastStatus ? app.lastStatus.stop_reason : null; },
  get connected() { return app.connState === 'connected'; },
  get lastStatus() { return app.lastStatus; },
  get welcome() { return app.welcome; },
  get lastAck() { return app.lastAck; },
  get acks() { return app.acks.slice(); },
  get horizon() { return app.horizon; },
  get events() { return events.items.slice(); },
  get history() { return events.history; },
  get plotPoints() { return series.t.length; },
  get plotUpdates() { return app.plotUpdates; },
  get plotRange() { return series.t.length ? [series.t[0], series.t[series.t.length - 1]] : null; },
  get bannerText() { return $('banner').textContent.replace(/\s+/g, ' ').trim(); },
  get framesRendered() { return view.frames; },
  get glRenderer() { return view.glRenderer; },
  // Debug hook: sends any object as it is; resolves with the server's ack.
  send: (obj) => (conn ? conn.send(obj).then((ack) => { if (ack) { app.lastAck = ack; app.acks.push(ack); } return ack; }) : Promise.resolve(null)),
});

function render() {
  const s = app.lastStatus;
  renderBanner($('banner'), { connState: app.connState, connReason: app.connReason, status: s, role: 'viewer' });
  if (s) {
    $('summary').textContent = `mode ${s.mode} · progress ${Math.round(100 * (s.progress || 0))}% · gripper ${fmt(s.gripper.x, 1)}, ${fmt(s.gripper.y, 1)}, ${fmt(s.gripper.z, 1)} m · clearance ${s.clearance.map((c) => fmt(c, 2)).join(' / ')} m · solve ${fmt(s.solve_ms, 1)} ms`;
  }
}

async function start() {
  let token = findToken(TOKEN_KEY);
  if (!token) { token = await promptToken($('tokenPrompt')); storeToken(TOKEN_KEY, token); }
  buildPlots();
  conn = makeConnection({
    role: 'viewer', token, client: 'dashboard',
    subscribe: { reference: { rate_hz: 1 }, horizon: { rate_hz: 5 }, map: { rate_hz: 1, radius: 20 } },
    onState: (s, reason) => {
      app.connState = s; app.connReason = reason;
      if (s === 'refused') askAgain(TOKEN_KEY, $('tokenPrompt'));
      events.addLocal('connection', s + (reason ? ': ' + reason : '')); render();
    },
    onMessage: (m) => {
      switch (m.type) {
        case 'welcome':
          app.welcome = m; view.setCrane(m.crane);
          events.newConnection();
          // What happened before this connection, from the black box (a server without one
          // says not_available; the list then starts now).
          conn.send({ type: 'history', limit: HISTORY_LIMIT }).then((ack) => {
            if (ack && !ack.ok && ack.error.code !== 'not_available') events.addLocal('history', `not loaded: ${ack.error.message}`);
          });
          break;
        case 'event_history': events.loadHistory(m); break;
        case 'status': app.lastStatus = m; push(m); view.setQ(m.q, m.gripper); view.setGoal(m.goal); render(); break;
        case 'horizon': app.horizon = m; view.setHorizon(m); break;
        case 'reference': app.reference = m; view.setReference(m); break;
        case 'map': view.setVoxels(m); break;
        case 'event': events.add(m); break;
      }
    },
  });
}
start();
