// The retrain worker: the same wasm core as the page, one job at a time. Protocol (JSON strings):
//   page → worker  {"type":"train","id":n,"config":{scenario,tau,observables,dilation,samples,seed,method}}
//   worker → page  {"type":"progress","id":n,"stage":"data|centres|fit|lqr","t":ms}
//                  {"type":"trained","id":n,"model":"<model JSON>","times":{…},"radius":ρ,…}
//                  {"type":"failed","id":n,"stage":"config|centres|fit|lqr|worker","message":"…"}
// A stale job is cancelled by terminating the worker (the page starts a fresh one).
import init, { handle_request } from '../pkg/cck_lab.js';

const ready = init().then(() => true, (e) => String(e));

self.onmessage = async (ev) => {
  const text = typeof ev.data === 'string' ? ev.data : JSON.stringify(ev.data);
  let id = 0;
  try { id = JSON.parse(text).id ?? 0; } catch (_) { /* handle_request reports it */ }
  const ok = await ready;
  if (ok !== true) {
    self.postMessage(JSON.stringify({ type: 'failed', id, stage: 'worker', message: `the wasm core did not load in the worker: ${ok}` }));
    return;
  }
  try {
    const out = handle_request(text, () => performance.now(), (stage) => {
      self.postMessage(JSON.stringify({ type: 'progress', id, stage, t: performance.now() }));
    });
    self.postMessage(out);
  } catch (e) {
    self.postMessage(JSON.stringify({ type: 'failed', id, stage: 'worker', message: `the retrain stopped: ${e}` }));
  }
};
self.postMessage(JSON.stringify({ type: 'hello' }));
