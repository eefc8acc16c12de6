// Stage progress bars: one row per stage, always in pipeline order (read, features, grid,
// core, matched, final) followed by the app's own last step, "views" (the result is
// transferred from the core's worker and the views are built). Each row has its name, a
// bar, the fraction or a state word, and, when the stage is over, the time it took.
import { h, fmtSeconds } from './dom.js';

/** Row order. Stages the core reports that are not listed here go before "views". */
export const PROGRESS_ORDER = ['read', 'features', 'grid', 'core', 'matched', 'final', 'views'];

/**
 * @param {HTMLElement} container
 * @returns {{start(names, done), update(stage, fraction, label?), finish(timings),
 *            finishStep(stage, seconds), fail(label), names(), order()}}
 */
export function createProgress(container) {
  const rows = new Map();
  let current = null, currentStart = 0;

  function rank(stage) {
    const i = PROGRESS_ORDER.indexOf(stage);
    return i < 0 ? PROGRESS_ORDER.length - 1.5 : i;
  }

  /** The row of `stage`, created in its place in PROGRESS_ORDER. */
  function row(stage) {
    let r = rows.get(stage);
    if (r) return r;
    const bar = h('div', { class: 'bar-fill' });
    const pct = h('span', { class: 'stage-pct' });
    const time = h('span', { class: 'stage-time' });
    const el = h('div', { class: 'stage-row', dataset: { stage } },
      h('span', { class: 'stage-name' }, stage), h('div', { class: 'bar' }, bar), pct, time);
    const after = [...rows.entries()].filter(([s]) => rank(s) > rank(stage))
      .sort(([a], [b]) => rank(a) - rank(b))[0];
    container.insertBefore(el, after ? after[1].el : null);
    r = { el, bar, pct, time, fraction: 0 };
    rows.set(stage, r);
    return r;
  }

  function set(r, fraction, label) {
    r.fraction = fraction;
    r.bar.style.width = `${Math.round(fraction * 100)}%`;
    r.pct.textContent = label || `${Math.round(fraction * 100)}%`;
  }

  function state(r, cls) {
    r.el.classList.remove('pending', 'running', 'finished', 'failed', 'skipped');
    r.el.classList.add(cls);
  }

  /** Closes the running row (it reached its end). */
  function closeCurrent() {
    const p = current && rows.get(current);
    if (p && p.el.classList.contains('running')) {
      set(p, 1);
      state(p, 'finished');
      p.time.textContent = fmtSeconds((performance.now() - currentStart) / 1000);
    }
    current = null;
  }

  return {
    /**
     * Clears the rows and creates `names` as pending; stages in `done` (kept from the
     * previous run, e.g. "read" on a re-mesh) are shown finished.
     */
    start(names = [], done = []) {
      rows.clear();
      container.replaceChildren();
      current = null;
      for (const n of names) { const r = row(n); set(r, 0); state(r, 'pending'); }
      for (const d of done) { const r = row(d.stage); set(r, 1); state(r, 'finished'); r.time.textContent = fmtSeconds(d.seconds); }
    },
    /** A progress tick; a new stage closes the previous one. `label` replaces the percent. */
    update(stage, fraction, label) {
      const r = row(stage);
      if (current !== stage) {
        closeCurrent();
        current = stage;
        currentStart = performance.now();
        state(r, 'running');
      }
      set(r, Math.max(0, Math.min(1, fraction || 0)), label);
    },
    /** Marks every timed stage done with the core's own timing; the rest not run. */
    finish(timings = []) {
      if (current !== 'views') closeCurrent();
      for (const t of timings) {
        const r = row(t.stage);
        set(r, 1);
        state(r, 'finished');
        r.time.textContent = fmtSeconds(t.seconds);
      }
      for (const [s, r] of rows) {
        if (s !== 'views' && r.el.classList.contains('pending')) { state(r, 'skipped'); r.pct.textContent = 'n/a'; }
      }
    },
    /** Ends one step (e.g. "views") with its time. */
    finishStep(stage, seconds) {
      const r = row(stage);
      set(r, 1);
      state(r, 'finished');
      r.time.textContent = fmtSeconds(seconds);
      if (current === stage) current = null;
    },
    /** A failed or cancelled run: the running row gets `label`, later rows are not run. */
    fail(label = 'failed') {
      for (const [s, r] of rows) {
        if (r.el.classList.contains('finished')) continue;
        if (s === current) { state(r, 'failed'); r.pct.textContent = label; } else { state(r, 'skipped'); r.pct.textContent = ''; }
      }
      current = null;
    },
    names() { return [...rows.keys()]; },
    /** Row stage names in the order they are drawn. */
    order() { return [...container.children].map((el) => el.dataset.stage); },
  };
}
