// Each mdBook theme picks the lab's matching one (light for light and rust, dark for coal,
// navy and ayu), whatever the reader's system prefers: the labs' `theme` attribute follows the
// class mdBook sets on <html>, also when the reader switches themes.
(() => {
  const root = document.documentElement;
  const sync = () => {
    const theme = /\b(light|rust)\b/.test(root.className) ? 'light' : 'dark';
    for (const lab of document.querySelectorAll('cck-lab')) if (lab.getAttribute('theme') !== theme) lab.setAttribute('theme', theme);
  };
  new MutationObserver(sync).observe(root, { attributes: true, attributeFilter: ['class'] });
  document.addEventListener('DOMContentLoaded', sync);
  sync();
})();
