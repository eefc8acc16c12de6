// Tiny DOM helpers for the panel (no framework).

/**
 * Creates an element: h('div', {class: 'x', onclick: f, dataset: {testid: 'y'}}, child, 'text').
 * Attributes starting with "on" become listeners; `dataset` fills data-*; others are attributes
 * (false/null skip the attribute).
 */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2), v);
    else if (k === 'dataset') Object.assign(el.dataset, v);
    else if (k === 'class') el.className = v;
    else if (k === 'text') el.textContent = v;
    else el.setAttribute(k, v === true ? '' : String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

/** Formats an integer with thousands separators. */
export function fmtInt(n) {
  return Number.isFinite(n) ? Math.round(n).toLocaleString('en-US') : '—';
}

/** Formats a number with `digits` decimals, or a dash. */
export function fmtNum(x, digits = 3) {
  return Number.isFinite(x) ? x.toFixed(digits) : '—';
}

/** Formats seconds as "12 ms" / "1.23 s". */
export function fmtSeconds(s) {
  if (!Number.isFinite(s)) return '';
  return s < 1 ? `${Math.round(s * 1000)} ms` : `${s.toFixed(2)} s`;
}

/** Starts a browser download of bytes or text. */
export function download(name, data, type = 'application/octet-stream') {
  const url = URL.createObjectURL(new Blob([data], { type }));
  const a = h('a', { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
