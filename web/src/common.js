// Pieces both pages share: theme, the status banner, the event list, the token prompt.
import { stopReasonText, forgetToken, storeToken } from './protocol.js';

export function initTheme(button) {
  let theme = 'day';
  try { theme = localStorage.getItem('craneassist.theme') || 'day'; } catch { /* none */ }
  const q = new URLSearchParams(location.search).get('theme');
  if (q === 'day' || q === 'night') theme = q;
  const listeners = [];
  const apply = (t) => {
    theme = t;
    document.documentElement.dataset.theme = t;
    if (button) button.textContent = t === 'day' ? 'Night' : 'Day';
    try { localStorage.setItem('craneassist.theme', t); } catch { /* none */ }
    listeners.forEach((f) => f(t));
  };
  if (button) button.addEventListener('click', () => apply(theme === 'day' ? 'night' : 'day'));
  apply(theme);
  return { get theme() { return theme; }, set: apply, onChange: (f) => { listeners.push(f); f(theme); } };
}

const STATE_WORDS = { idle: 'Idle', planning: 'Planning', moving: 'Moving', stopping: 'Stopping', stopped: 'Stopped', reached: 'Reached', fault: 'Fault' };

// The banner shows the connection first: without a fresh status the crane is stopping
// (the server's operator-link watchdog), whatever the last status said.
export function renderBanner(el, { connState, connReason, status, role }) {
  const stateEl = el.querySelector('.state'), reasonEl = el.querySelector('.reason'), connEl = el.querySelector('.conn');
  let cls, stateText, reasonText;
  if (connState !== 'connected') {
    cls = 'lost';
    if (connState === 'refused') { stateText = 'Refused'; reasonText = `Not connected: ${connReason || 'token refused'}`; }
    else if (connState === 'connecting') { stateText = 'Connecting'; reasonText = 'Not connected yet — the crane does not move without this display'; }
    else { stateText = 'No link'; reasonText = role === 'operator' ? 'Not connected — crane stopping' : 'Not connected — no live data'; }
    connEl.textContent = connState === 'connecting' ? 'connecting…' : 'NOT CONNECTED';
  } else {
    const s = status ? status.state : 'idle';
    cls = s;
    stateText = STATE_WORDS[s] || s;
    const sr = status && status.stop_reason;
    if (sr) reasonText = `${stopReasonText(sr)} (${sr.code})`;
    else if (status && status.state === 'moving' && status.mode && status.mode !== 'auto') {
      const MODE = { manual: 'Manual', assist: 'Assist', tip: 'Tip control' };
      reasonText = `${MODE[status.mode] || status.mode}: on the joystick${typeof status.gate === 'number' && status.gate < 0.95 ? `, assist holding back (${Math.round(100 * status.gate)} %)` : ''}`;
    } else if (status && status.state === 'moving') reasonText = status.eta !== null && status.eta !== undefined ? `To the goal, about ${Math.max(0, status.eta).toFixed(0)} s left` : 'To the goal';
    else if (status && status.state === 'reached') reasonText = 'At the goal';
    else if (status && status.state === 'planning') reasonText = 'Planning a path';
    else reasonText = status ? `Mode ${status.mode}` : 'Waiting for status';
    connEl.textContent = 'CONNECTED';
  }
  el.className = `s-${cls}`;
  document.body.classList.toggle('lost', connState !== 'connected');
  stateEl.textContent = stateText;
  reasonEl.textContent = reasonText;
  el.dataset.state = cls;
}

// Newest first. Items come live (event messages, and this page's own notes), or from the
// black box (loadHistory: an event_history answer, the events from before the connection's
// welcome). Each connection's welcome starts a generation: its history replaces what the
// list held from earlier connections, which the history holds too (and the gap between).
export class EventList {
  constructor(ul, max = 100) {
    this.ul = ul; this.max = max; this.items = []; this.generation = 0; this.history = null;
  }
  newConnection() { this.generation += 1; }
  add(ev) {
    this.items.unshift({ ...ev, at: Date.now() / 1000, gen: this.generation });
    if (this.items.length > this.max) this.items.pop();
    this.ul.prepend(this.itemElement(this.items[0]));
    while (this.ul.children.length > this.max) this.ul.lastChild.remove();
  }
  addLocal(kind, text) { this.add({ kind, text, time: NaN, code: '', local: true }); }
  loadHistory(msg) {
    const gen = this.generation;
    const since = this.items.filter((i) => i.gen === gen);
    const notes = this.items.filter((i) => i.gen !== gen && i.local);
    const past = msg.events.map((e) => ({ ...e, at: e.utc, gen, past: true }));
    const older = notes.concat(past).sort((a, b) => b.at - a.at);
    this.items = since.concat(older).slice(0, this.max);
    this.history = { events: past.length, more: !!msg.more, error: msg.error || '' };
    this.ul.replaceChildren(...this.items.map((i) => this.itemElement(i)));
    if (msg.error) this.addLocal('history', `incomplete: ${msg.error}`);
    if (msg.more) {
      const li = document.createElement('li');
      li.className = 'more';
      li.textContent = 'Older events are in the black box (craneassist log).';
      this.ul.appendChild(li);
    }
  }
  itemElement(ev) {
    const li = document.createElement('li');
    li.className = `k-${ev.kind}${ev.past ? ' past' : ''}`;
    const t = document.createElement('span');
    t.className = 't';
    if (ev.past) {
      t.textContent = new Date(ev.utc * 1000).toLocaleTimeString([], { hour12: false }) + (ev.this_run ? '' : ' earlier run');
    } else {
      t.textContent = Number.isFinite(ev.time) ? ev.time.toFixed(1) + ' s' : '';
    }
    li.appendChild(t);
    li.appendChild(document.createTextNode(`${ev.kind}: ${ev.text}${ev.code ? ` [${ev.code}]` : ''}`));
    return li;
  }
}

// Shows the token prompt and resolves with the token typed in.
export function promptToken(el) {
  el.style.display = 'flex';
  const form = el.querySelector('form'), input = el.querySelector('input');
  input.focus();
  return new Promise((resolve) => {
    form.addEventListener('submit', (e) => {
      e.preventDefault();
      if (!input.value) return;
      el.style.display = 'none';
      resolve(input.value.trim());
    });
  });
}

// A refused token: forgotten, asked for again, and the page starts over with the new one.
export function askAgain(key, promptEl) {
  forgetToken(key);
  promptToken(promptEl).then((token) => { storeToken(key, token); location.reload(); });
}
