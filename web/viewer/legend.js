// Colour legend overlay of the viewer (DOM only): a gradient bar with range labels for the
// scaled Jacobian, or swatches for refinement levels and cell origins.
import { sjGradientCss, INVERTED_RGB, LEVEL_RGB, ORIGIN_RGB, ORIGIN_NAMES, paletteRgb } from './colors.js';

/**
 * Fills `el` with the legend of a colour mode.
 * @param {HTMLElement} el
 * @param {'sj'|'level'|'origin'|'plain'} mode
 * @param {{levels?: number[], origins?: number[], minSj?: number, maxSj?: number}} info counts per
 *        level / origin of the shown stage, and its scaled Jacobian range
 */
export function renderLegend(el, mode, info = {}) {
  el.replaceChildren();
  el.hidden = mode === 'plain';
  if (mode === 'sj') {
    el.append(title('Scaled Jacobian'));
    const bar = div('legend-bar');
    bar.style.background = sjGradientCss();
    el.append(bar, labels(['0', '0.25', '0.5', '0.75', '1']));
    el.append(swatchRow(INVERTED_RGB, '≤ 0 (inverted)'));
    if (Number.isFinite(info.minSj)) {
      el.append(div('legend-note', `range ${info.minSj.toFixed(3)} … ${(info.maxSj ?? 1).toFixed(3)}`));
    }
  } else if (mode === 'level') {
    el.append(title('Refinement level'));
    (info.levels || []).forEach((n, i) => {
      if (n) el.append(swatchRow(paletteRgb(LEVEL_RGB, i), `level ${i}`, n));
    });
  } else if (mode === 'origin') {
    el.append(title('Cell origin'));
    (info.origins || []).forEach((n, i) => {
      if (n) el.append(swatchRow(paletteRgb(ORIGIN_RGB, i), ORIGIN_NAMES[i] || `origin ${i}`, n));
    });
  }
}

function div(cls, text) {
  const d = document.createElement('div');
  d.className = cls;
  if (text !== undefined) d.textContent = text;
  return d;
}

function title(text) { return div('legend-title', text); }

function labels(list) {
  const row = div('legend-labels');
  for (const t of list) row.append(div('', t));
  return row;
}

function swatchRow(rgb, text, count) {
  const row = div('legend-row');
  const sw = div('legend-swatch');
  sw.style.background = `rgb(${rgb.join(',')})`;
  row.append(sw, div('', text));
  if (count !== undefined) row.append(div('legend-count', count.toLocaleString('en-US')));
  return row;
}
