// Stage progress bars: one row per stage with its name, a bar, the fraction and, when the
// stage is over, the time it took.
import { h, fmtSeconds } from './dom.js';

/**
 * @param {HTMLElement} container
 * @returns {{start(names), update(stage, fraction), finish(timings), fail(), rows()}}
 */
export function createProgress(container) {
  const rows = new Map();
  let current = null, currentStart = 0;

  function row(stage) {
    let r = rows.get(stage);
    if (r) return r;
    const bar = h('div', { class: 'bar-fill' });
    const pct = h('span', { class: 'stage-pct' });
    const time = h('span', { class: 'stage-time' });
    const el = h('div', { class: 'stage-row', dataset: { stage } },
      h('span', { class: 'stage-name' }, stage), h('div', { class: 'bar' }, bar), pct, time);
    container.append(el);
    r = { el, bar, pct, time, fraction: 0 };
    rows.set(stage, r);
    return r;
  }

  function set(r, fraction) {
    r.fraction = fraction;
    r.bar.style.width = `${Math.round(fraction * 100)}%`;
    r.pct.textContent = `${Math.round(fraction * 100)}%`;
  }

  return {
    /** Clears the rows and pre-creates the expected stages (from the previous run). */
    start(names = []) {
      rows.clear();
      container.replaceChildren();
      current = null;
      for (const n of names) { const r = row(n); set(r, 0); r.el.classList.add('pending'); }
    },
    update(stage, fraction) {
      const r = row(stage);
      if (current !== stage) {
        if (current && rows.get(current)) {
          const p = rows.get(current);
          set(p, 1);
          p.el.classList.replace('running', 'finished');
          p.time.textContent = fmtSeconds((performance.now() - currentStart) / 1000);
        }
        current = stage;
        currentStart = performance.now();
        r.el.classList.remove('pending');
        r.el.classList.add('running');
      }
      set(r, Math.max(0, Math.min(1, fraction || 0)));
    },
    /** Marks every timed stage done with the core's own timing. */
    finish(timings = []) {
      for (const t of timings) {
        const r = row(t.stage);
        container.append(r.el);  // rows in the core's stage order
        set(r, 1);
        r.el.classList.remove('pending', 'running');
        r.el.classList.add('finished');
        r.time.textContent = fmtSeconds(t.seconds);
      }
      for (const r of rows.values()) {
        if (!timings.some((t) => t.stage === r.el.dataset.stage)) container.append(r.el);
        if (r.el.classList.contains('pending')) { r.el.classList.add('skipped'); r.pct.textContent = 'n/a'; }
      }
      current = null;
    },
    fail(label = 'failed') {
      for (const r of rows.values()) {
        if (!r.el.classList.contains('finished')) {
          r.el.classList.remove('running', 'pending');
          r.el.classList.add('failed');
          r.pct.textContent = r.el.dataset.stage === current ? label : '';
        }
      }
      current = null;
    },
    names() { return [...rows.keys()]; },
  };
}
