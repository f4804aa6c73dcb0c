// <cck-lab>: the whole lab as a custom element. One script tag on any page:
//   <script type="module" src="/cck-lab.js"></script>
//   <cck-lab scenario="walls" preset="aware" seed="3" autoplay compact></cck-lab>
// Attributes: scenario, tau (or T), observables (or M), dilation (or eps), samples (or N), seed,
// kmeans (cluster the first … samples only; 0 = all, the authors'), method (cck|dmdc), preset (A|B|C|D|aware|unaware), autoplay ("false" starts paused),
// compact (a small control set), backend="webgl2" (forces WebGL2), url-state (sync with the URL).
// Several elements on one page run independently: each has its own simulation, renderer and
// retrain worker (they share the loaded wasm module).
import { LabApp } from './js/app.js';
import { loadCore } from './js/wasm.js';

const here = new URL('.', import.meta.url);
if (!document.querySelector('link[data-cck-lab-style]')) {
  const link = document.createElement('link');
  link.rel = 'stylesheet';
  link.href = new URL('style.css', here).href;
  link.setAttribute('data-cck-lab-style', '');
  document.head.append(link);
}

class CckLab extends HTMLElement {
  // The lab is built once the wasm core is loaded: its presets and constants come from the core.
  connectedCallback() {
    if (this.ready) return;
    const status = document.createElement('div');
    status.className = 'cck-status';
    status.setAttribute('data-testid', 'model-status');
    status.setAttribute('data-model-version', '0');
    status.setAttribute('role', 'status');
    status.textContent = 'loading the wasm core…';
    this.replaceChildren(status);
    this.ready = loadCore().then((core) => {
      this.app = new LabApp(this, core, {
        mode: this.hasAttribute('compact') ? 'compact' : 'full',
        urlState: this.hasAttribute('url-state'),
        attrs: (k) => (this.hasAttribute(k) ? this.getAttribute(k) : null),
      });
      return this.app.start();
    }, (e) => { status.textContent = `The wasm core did not load: ${e}`; });
  }
  // For tests and benchmarks.
  stats() { return this.app?.stats(); }
}

if (!customElements.get('cck-lab')) customElements.define('cck-lab', CckLab);
