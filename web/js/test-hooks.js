// The browser tests' hooks on a lab (tests/e2e/reliability.mjs, soak.mjs). They exist only
// where the core is a test build (the cargo feature test-hooks, `cargo xtask e2e`): app.js
// installs them when the core exports debug_panic, which the page's own build does not.

export function installTestHooks(app, exports) {
  Object.assign(app, {
    // Makes the next frame panic inside wasm (the internal-error path).
    debugPanic() {
      const body = app.frameBody;
      app.frameBody = () => { app.frameBody = body; exports.debug_panic(); };
    },
    // Kills the retrain worker mid-retrain. 'terminate': silently, as the browser would (only
    // the watchdog can notice); 'crash': the next job's worker throws an uncaught error instead.
    debugKillWorker(mode = 'terminate') {
      if (mode === 'crash') { app.nextRequestExtra = { debug: 'crash' }; return; }
      app.worker?.terminate(); // the page is not told: its bookkeeping still has the job running
    },
    // Loses the graphics device: WebGPU's device.destroy(), WebGL2's WEBGL_lose_context.
    debugLoseDevice() {
      if (app.backendEl.textContent === 'WebGPU') app.renderer?.debug_destroy_device();
      else app.canvas.getContext('webgl2')?.getExtension('WEBGL_lose_context')?.loseContext();
    },
    // Steps per frame instead of real time (0: real time), for the soak test.
    debugTurbo(steps) { app.turbo = Math.max(0, Math.floor(steps)); },
  });
}
