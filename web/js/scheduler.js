// When the lab retrains: a state machine over the settings' changes and the retrain worker's
// jobs, with no DOM and an injected clock, so that it is tested in Node (tests/e2e/unit/scheduler.test.mjs).
//
// At most one job runs and one request waits. Two parts, each in one state at a time:
//   the request  none → pending (a timer; `leading` when it fires at the end of this task)
//                     → due (the timer fired: start it, or queue it behind the running job)
//   the job      idle → running → idle; while running, a due request is `queued`, `patient`
//                (mid-drag: it waits for the job however long, up to `patienceMs`) or not
//                (the input has stopped: it waits `waitForJobMs`, then the job is stale).
// Transitions:
//   request()  a change. The first one after a quiet spell (no change for `debounceMs`, nothing
//              pending, running or queued) is leading: due at the end of the current task, so
//              that settings changed together make one job. The rest of a burst coalesce into
//              the pending one, due `debounceMs` after the last change but at most `maxWaitMs`
//              after the first, so a drag retrains as often as the worker keeps up.
//   due        trailing when the input has stopped for the debounce (the end of a drag, a typed
//              value), not `maxWaitMs` passed mid-drag. Idle job: start. Running: the trailing
//              request flags the job stale (`flagStale()`: it stops in place where it can) and
//              queues impatient; a mid-drag one queues patient (its job's model is the drag's
//              latest). After a mid-drag request, a quiet check: if the input then stops, the
//              queued request is the drag's last and becomes trailing.
//   queued timer  the job is given up: flagged stale if it was not yet (one more wait for its
//              answer), else `terminate()`d; then the queued request starts.
//   ended()    the running job answered (or its worker was lost); next() starts a queued request.
//   cancel()   drops the pending and queued requests and ends the running job (a preset or an
//              imported model replaces them).
// `jobs` counts what happened (requested, coalesced, leading, cancelled, maxQueued), for the
// page's reliability() and the browser tests.

export const DEBOUNCE_MS = 60;
// As short as the debounce: a drag then retrains as often as the worker keeps up, with the
// final value's model no later and the page's own frames no fewer (bench-slider.mjs;
// docs/performance.md).
export const MAX_WAIT_MS = 60;
export const WAIT_FOR_JOB_MS = 150;
// A timer may fire a millisecond early: the input counts as stopped this close to the debounce.
const EARLY_MS = 2;

export const realClock = Object.freeze({
  now: () => performance.now(),
  setTimeout: (fn, ms) => setTimeout(fn, ms),
  clearTimeout: (t) => clearTimeout(t),
});

export class RetrainScheduler {
  // start(): starts a job for the current settings (the owner calls started() in it);
  // flagStale(): flags the running job stale where its worker can stop it in place (true if it
  // did); terminate(): ends the running job by terminating its worker; waiting(text): a line for
  // the user while a request waits.
  constructor({ start, flagStale = () => false, terminate = () => {}, waiting = () => {}, clock = realClock, jobs = {},
    debounceMs = DEBOUNCE_MS, maxWaitMs = MAX_WAIT_MS, waitForJobMs = WAIT_FOR_JOB_MS, patienceMs = 60_000 } = {}) {
    Object.assign(this, { start, flagStale, terminate, waiting, clock, debounceMs, maxWaitMs, waitForJobMs, patienceMs });
    this.jobs = Object.assign(jobs, { requested: 0, coalesced: 0, leading: 0, cancelled: 0, maxQueued: 0, ...jobs });
    this.pending = null; // { timer, since, leading }
    this.queued = null; // { timer, patient }
    this.quiet = null; // the quiet check's timer
    this.running = false;
    this.lastRequest = -Infinity; // when the last change asked for a retrain
  }

  // 'idle', 'pending', 'running', 'running, pending', 'running, queued', 'running, queued, pending'.
  get phase() {
    if (!this.running) return this.pending ? 'pending' : 'idle';
    return ['running', this.queued && 'queued', this.pending && 'pending'].filter(Boolean).join(', ');
  }

  request(delay = this.debounceMs) {
    const now = this.clock.now();
    this.jobs.requested++;
    const quiet = now - this.lastRequest >= this.debounceMs;
    this.lastRequest = now;
    const p = this.pending;
    // A leading request stays leading for the rest of its task (delay 0).
    const leading = p ? p.leading : !this.running && !this.queued && quiet;
    if (leading && !p) this.jobs.leading++;
    if (p) { this.clock.clearTimeout(p.timer); this.jobs.coalesced++; }
    const since = p ? p.since : now;
    const wait = leading ? 0 : Math.max(0, Math.min(delay, since + this.maxWaitMs - now));
    this.waiting('retrain queued…');
    this.pending = { since, leading, timer: this.clock.setTimeout(() => this.due(leading, delay), wait) };
    this.countQueued();
  }

  due(leading, delay) {
    this.pending = null;
    const trailing = !leading && this.clock.now() - this.lastRequest >= delay - EARLY_MS;
    this.retrain(trailing);
    if (!leading && !trailing) this.armQuietCheck(delay);
  }

  // After a request that fell due mid-drag: if the input then stops, that request, queued
  // behind the running job, is the drag's last, and the running job is stale for good.
  armQuietCheck(delay) {
    this.clock.clearTimeout(this.quiet);
    this.quiet = this.clock.setTimeout(() => {
      this.quiet = null;
      if (this.pending || this.clock.now() - this.lastRequest < delay - EARLY_MS) return;
      if (this.running && this.queued) this.retrain(true);
    }, Math.max(0, this.lastRequest + delay - this.clock.now()));
  }

  // A request is due: it starts, or waits for the running job (see the table above). A second
  // request while one is queued changes nothing: the settings are read when it starts.
  retrain(trailing = false) {
    if (!this.running) { this.start(); return; }
    if (trailing) this.flagStale();
    if (this.queued && trailing && this.queued.patient) { this.clock.clearTimeout(this.queued.timer); this.queued = null; }
    if (!this.queued) {
      this.queued = { patient: !trailing, timer: this.clock.setTimeout(() => this.giveUp(), trailing ? this.waitForJobMs : this.patienceMs) };
      this.waiting('retrain queued after the running one…');
    }
    this.countQueued();
  }

  giveUp() {
    const q = this.queued;
    this.queued = null;
    if (this.running) {
      if (this.flagStale()) { this.queued = { ...q, timer: this.clock.setTimeout(() => this.giveUp(), this.waitForJobMs) }; return; }
      this.terminate();
      this.running = false;
      this.jobs.cancelled++; // the stale job
    }
    this.start();
  }

  // The owner started a job.
  started() {
    this.running = true;
    this.countQueued();
  }

  // The running job ended (answered, cancelled in place, or its worker was lost).
  ended() {
    this.running = false;
  }

  // Starts the queued request, if one waited for the job that ended; true if one did.
  next() {
    if (!this.queued) return false;
    this.clock.clearTimeout(this.queued.timer);
    this.queued = null;
    this.start();
    return true;
  }

  cancel() {
    if (this.pending) this.clock.clearTimeout(this.pending.timer);
    this.clock.clearTimeout(this.quiet);
    if (this.queued) this.clock.clearTimeout(this.queued.timer);
    this.pending = this.queued = this.quiet = null;
    if (this.running) { this.terminate(); this.jobs.cancelled++; }
    this.running = false;
  }

  countQueued() {
    const n = (this.running ? 1 : 0) + (this.pending || this.queued ? 1 : 0);
    this.jobs.maxQueued = Math.max(this.jobs.maxQueued, n);
  }
}
