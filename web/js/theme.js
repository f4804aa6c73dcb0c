// The lab's theme, light or dark, for what CSS cannot colour: the wgpu scene and the plot
// canvases. It is the theme style.css gives the element (its computed color-scheme: the theme
// attribute, else the reader's prefers-color-scheme); cck-lab.js calls setTheme again when
// either changes. The element then carries data-scene-theme="light"|"dark": the plots
// (plots.js) and the scene's labels and HUD (style.css) follow it, and the renderer draws its
// next frame in that palette (view.js frameBody), on the same device. Methods of LabApp.
import { scene_palette } from '../pkg/cck_lab.js';

// The theme style.css resolved for `element`.
export function themeOf(element) {
  return /\blight\b/.test(getComputedStyle(element).colorScheme) ? 'light' : 'dark';
}

// The scene's colours that the legend's swatches show (custom properties on the element).
const SWATCHES = ['arrow_f', 'arrow_u', 'wall_hot', 'torsion'];

export const themeMethods = {
  setTheme(theme) {
    if (theme !== 'light' && theme !== 'dark') throw new Error(`theme must be "light" or "dark", not ${JSON.stringify(theme)}`);
    if (theme === this.theme) return;
    this.theme = theme;
    this.root.setAttribute('data-scene-theme', theme);
    const palette = JSON.parse(scene_palette(theme));
    for (const part of SWATCHES) this.root.style.setProperty(`--scene-${part.replace('_', '-')}`, palette[part]);
    // The plots redraw in the new colours at the next frame (as after a resize).
    this.drawnInfo = undefined; this.predT = -1; this.plotKey = undefined;
    this.search?.draw(); // and the search's heatmaps at once
  },
};
