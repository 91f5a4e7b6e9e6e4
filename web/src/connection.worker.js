// The Worker side of WorkerConnection (protocol.js): owns the WebSocket, the heartbeat
// and the status watchdog; forwards messages, states and acks to the page.
import { Connection } from './protocol.js';

let conn = null;
self.onmessage = (e) => {
  const d = e.data;
  if (d.op === 'open' && !conn) {
    conn = new Connection({
      ...d.opts,
      onState: (state, reason) => self.postMessage({ ev: 'state', state, reason }),
      onMessage: (msg) => self.postMessage({ ev: 'message', msg }),
      onBinary: (slice) => self.postMessage({ ev: 'binary', slice }),
    });
    setInterval(() => { if (conn.heartbeatStats) self.postMessage({ ev: 'stats', heartbeat: { ...conn.heartbeatStats } }); }, 500);
  } else if (d.op === 'send' && conn) {
    conn.send(d.obj).then((ack) => self.postMessage({ ev: 'ack', req: d.req, ack }));
  } else if (d.op === 'stream' && conn) {
    conn.stream(d.obj, d.periodMs, d.holdMs);
  } else if (d.op === 'close' && conn) {
    conn.close();
  }
};
