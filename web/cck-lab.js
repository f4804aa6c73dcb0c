// <cck-lab>: the whole lab as a custom element. One script tag on any page:
//   <script type="module" src="/cck-lab.js"></script>
//   <cck-lab scenario="walls" preset="aware" seed="3" autoplay compact></cck-lab>
// Attributes: scenario, tau (or T), observables (or M), dilation (or eps), samples (or N), seed,
// kmeans (cluster the first … samples only; 0 = all, the authors'), method (cck|dmdc), preset (A|B|C|D|aware|unaware), autoplay ("false" starts paused),
// compact (a small control set), backend="webgl2" (forces WebGL2), url-state (sync with the URL),
// controller (lqr|mpc), horizon (or H), u-max, f-max (the control law, docs/method.md §16),
// antialias (auto|on|off: the scene's MSAA; auto turns it off when frames come late with it).
// theme="light"|"dark" (the colours; by default the reader's prefers-color-scheme).
// Several elements on one page run independently: each has its own simulation, renderer and
// retrain worker; they share the wasm module, fetched and compiled once per page (js/wasm.js).
// A lab scrolled out of view pauses (its simulation and render loop) and resumes in view.
// The element carries data-reduced-motion while the reader prefers reduced motion (the scene
// then draws no trail), data-offscreen while it is paused out of view, and data-scene-theme
// (light or dark): the theme its scene and plots are drawn in, switched when the theme changes.
import { LabApp } from './js/app.js';
import { loadCore } from './js/wasm.js';
import { themeOf } from './js/theme.js';

const here = new URL('.', import.meta.url);
if (!document.querySelector('link[data-cck-lab-style]')) {
  const link = document.createElement('link');
  link.rel = 'stylesheet';
  link.href = new URL('style.css', here).href;
  link.setAttribute('data-cck-lab-style', '');
  link.addEventListener('load', () => retheme()); // a lab built before the styles came picks its theme again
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
      addTooltips(this.app);
      watchMotion(this);
      watchTheme(this);
      const started = this.app.start();
      visibility().observe(this);
      return started;
    }, (e) => {
      status.textContent = `The wasm core did not load: ${e}`;
      status.classList.add('cck-failed');
    });
  }
  disconnectedCallback() { observer?.unobserve(this); }
  // For tests and benchmarks.
  stats() { return this.app?.stats(); }
}

// Tooltips with the units of the model's settings (the paper's symbols; docs/method.md).
const TOOLTIPS = {
  tau: 'pre-filter time constant T, in seconds: the actuator filter Ḟ = (u − F)/T makes the force F lag the command u; larger T, slower F',
  observables: 'observables M, a count: the RBF centres of the lifted model (k-means++ on the data)',
  dilation: 'RBF dilation ε, in the units of the state (m, rad, m/s, rad/s, N) to the power ½: observable i is exp(−‖x − cᵢ‖ / ε²); small ε, narrow observables; large ε, wide ones',
  samples: 'training samples N, a count of simulation steps of Δt = 0.01 s (N = 50 000 is 500 s of data)',
};
function addTooltips(app) {
  for (const [key, text] of Object.entries(TOOLTIPS)) {
    const input = app.inputs?.[key]?.input;
    if (!input) continue;
    const label = input.closest('label') ?? input;
    if (!label.title) label.title = text;
    if (!input.title) input.title = text;
  }
}

// prefers-reduced-motion, as an attribute the lab's view reads.
const reducedMotion = matchMedia('(prefers-reduced-motion: reduce)');
const motionWatchers = new Set();
reducedMotion.addEventListener('change', () => { for (const lab of motionWatchers) lab.toggleAttribute('data-reduced-motion', reducedMotion.matches); });
function watchMotion(lab) {
  lab.toggleAttribute('data-reduced-motion', reducedMotion.matches);
  motionWatchers.add(lab);
}

// The theme of each lab's scene and plots: again whenever the element's theme attribute, the
// page's data-theme or the reader's prefers-color-scheme changes (style.css resolves them).
const themeWatchers = new Set();
const retheme = () => { for (const lab of themeWatchers) lab.app?.setTheme(themeOf(lab)); };
matchMedia('(prefers-color-scheme: light)').addEventListener('change', retheme);
new MutationObserver(retheme).observe(document.documentElement, { attributes: true, attributeFilter: ['data-theme', 'class'] });
function watchTheme(lab) {
  themeWatchers.add(lab);
  new MutationObserver(() => lab.app?.setTheme(themeOf(lab))).observe(lab, { attributes: true, attributeFilter: ['theme'] });
  lab.app.setTheme(themeOf(lab));
}

// One IntersectionObserver for the page's labs: out of view a lab pauses, in view it resumes.
let observer = null;
function visibility() {
  observer ??= new IntersectionObserver((entries) => {
    for (const e of entries) e.target.app?.setVisible?.(e.isIntersecting);
  }, { rootMargin: '64px' });
  return observer;
}

// On a page of embedded labs, h or ? opens the first lab's help even when no lab has the focus
// (a full lab, as on index.html, takes its keys from the whole page itself).
window.addEventListener('keydown', (e) => {
  if (e.defaultPrevented || e.ctrlKey || e.metaKey || e.altKey || !(e.key === 'h' || e.key === '?')) return;
  const t = e.target;
  if (t instanceof Element && (t.closest('cck-lab') || t.closest('input, textarea, select, [contenteditable]'))) return;
  const lab = document.querySelector('cck-lab');
  const app = lab?.app;
  if (!app || app.mode === 'full') return;
  lab.scrollIntoView({ block: 'nearest' });
  lab.focus({ preventScroll: true }); // so that Escape and the lab's keys reach it
  app.toggleHelp(true);
  e.preventDefault();
});

if (!customElements.get('cck-lab')) customElements.define('cck-lab', CckLab);
