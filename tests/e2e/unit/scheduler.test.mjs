// The retrain scheduler (web/js/scheduler.js) on a clock that moves only when told:
// `node --test tests/e2e/unit/` (`cargo xtask test-web` runs it first).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { RetrainScheduler, DEBOUNCE_MS, MAX_WAIT_MS, WAIT_FOR_JOB_MS } from '../../../web/js/scheduler.js';

// Time moves only in advance(); timers fire in time order (those they set too).
class ManualClock {
  constructor() { this.t = 1000; this.timers = new Map(); this.nextId = 1; }
  now() { return this.t; }
  setTimeout(fn, ms) { const id = this.nextId++; this.timers.set(id, { at: this.t + Math.max(0, ms), fn, id }); return id; }
  clearTimeout(id) { this.timers.delete(id); }
  advance(ms) {
    const end = this.t + ms;
    for (;;) {
      const due = [...this.timers.values()].filter((x) => x.at <= end).sort((a, b) => a.at - b.at || a.id - b.id)[0];
      if (!due) break;
      this.timers.delete(due.id);
      this.t = due.at;
      due.fn();
    }
    this.t = end;
  }
}

// A scheduler whose jobs are recorded: `log` has 'start', 'flag', 'terminate' in order;
// `stoppable` says whether flagStale reaches the job (a cross-origin isolated page).
function setup({ stoppable = true } = {}) {
  const clock = new ManualClock();
  const log = [];
  let flagged = false;
  const s = new RetrainScheduler({
    clock,
    start: () => { log.push('start'); flagged = false; s.started(); },
    flagStale: () => { if (!stoppable || flagged) return false; flagged = true; log.push('flag'); return true; },
    terminate: () => log.push('terminate'),
  });
  // The running job answers.
  const finish = () => { s.ended(); s.next(); };
  return { clock, log, s, finish };
}

test('the first change after a quiet spell starts at the end of its task', () => {
  const { clock, log, s } = setup();
  s.request();
  s.request(); // a second slider in the same task: the same job
  assert.equal(s.phase, 'pending');
  clock.advance(0);
  assert.deepEqual(log, ['start']);
  assert.equal(s.phase, 'running');
  assert.deepEqual([s.jobs.requested, s.jobs.coalesced, s.jobs.leading], [2, 1, 1]);
});

test('a burst is debounced and a long one still retrains every MAX_WAIT_MS', () => {
  const { clock, log, s, finish } = setup();
  s.request();
  clock.advance(0);
  finish();
  // Changes every 16 ms for 300 ms, each job done at once.
  for (let t = 0; t < 300; t += 16) {
    s.request();
    clock.advance(16);
    if (s.running) finish();
  }
  const during = log.filter((x) => x === 'start').length - 1;
  assert.ok(during >= Math.floor(300 / MAX_WAIT_MS) - 1 && during <= Math.ceil(300 / MAX_WAIT_MS) + 1, `${during} jobs during the drag`);
  clock.advance(DEBOUNCE_MS);
  if (s.running) finish();
  assert.equal(s.phase, 'idle');
  assert.ok(s.jobs.maxQueued <= 2);
});

test('a request due mid-drag waits for the running job, however long, and is not flagged', () => {
  const { clock, log, s, finish } = setup();
  s.request();
  clock.advance(0); // job 1 runs
  for (let i = 0; i < 10; i++) { s.request(); clock.advance(16); } // the drag goes on
  assert.equal(s.phase, 'running, queued, pending');
  assert.deepEqual(log, ['start'], 'no stale flag mid-drag');
  clock.advance(DEBOUNCE_MS);
  // The input stopped: the queued request is the drag's last, the running job stale.
  assert.deepEqual(log, ['start', 'flag']);
  finish(); // the flagged job answers "cancelled"
  assert.deepEqual(log, ['start', 'flag', 'start']);
});

test('a change after the input stopped flags a long job and starts once it answers', () => {
  const { clock, log, s, finish } = setup();
  s.request();
  clock.advance(0);
  clock.advance(500);
  s.request();
  clock.advance(DEBOUNCE_MS); // trailing: due with the job still running
  assert.deepEqual(log, ['start', 'flag']);
  assert.equal(s.phase, 'running, queued');
  finish();
  assert.deepEqual(log, ['start', 'flag', 'start']);
  assert.equal(s.jobs.cancelled, 0, 'the owner counts a job stopped in place');
});

test('a job that does not stop is terminated WAIT_FOR_JOB_MS after its flag', () => {
  const { clock, log, s } = setup();
  s.request();
  clock.advance(0);
  clock.advance(500);
  s.request();
  clock.advance(DEBOUNCE_MS);
  clock.advance(WAIT_FOR_JOB_MS); // flagged already: terminated, the request starts
  assert.deepEqual(log, ['start', 'flag', 'terminate', 'start']);
  assert.equal(s.jobs.cancelled, 1);
  assert.equal(s.phase, 'running');
});

test('where the flag cannot reach the job, it is terminated after WAIT_FOR_JOB_MS', () => {
  const { clock, log, s } = setup({ stoppable: false });
  s.request();
  clock.advance(0);
  clock.advance(500);
  s.request();
  clock.advance(DEBOUNCE_MS + WAIT_FOR_JOB_MS - 1);
  assert.deepEqual(log, ['start']);
  clock.advance(1);
  assert.deepEqual(log, ['start', 'terminate', 'start']);
});

test('a job that answers in time keeps its worker and the queued request follows it', () => {
  const { clock, log, s, finish } = setup({ stoppable: false });
  s.request();
  clock.advance(0);
  s.retrain(); // as a debounced request due while the short job runs
  s.retrain();
  clock.advance(20);
  finish();
  assert.deepEqual(log, ['start', 'start']);
  finish();
  assert.equal(s.phase, 'idle');
  assert.equal(s.jobs.cancelled, 0);
});

test('a patient request gives up only after patienceMs', () => {
  const { clock, log, s } = setup();
  s.patienceMs = 4000;
  s.request();
  clock.advance(0);
  s.retrain(false);
  clock.advance(3999);
  assert.deepEqual(log, ['start']);
  clock.advance(1); // flagged first, then terminated WAIT_FOR_JOB_MS later
  assert.deepEqual(log, ['start', 'flag']);
  clock.advance(WAIT_FOR_JOB_MS);
  assert.deepEqual(log, ['start', 'flag', 'terminate', 'start']);
});

test('cancel drops what is pending and queued and ends the running job', () => {
  const { clock, log, s } = setup();
  s.request();
  clock.advance(0);
  s.retrain(false);
  s.request();
  s.cancel();
  assert.equal(s.phase, 'idle');
  clock.advance(100_000);
  assert.deepEqual(log, ['start', 'terminate']);
  assert.equal(s.jobs.cancelled, 1);
  assert.equal(s.next(), false);
});
