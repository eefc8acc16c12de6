// Colour maps for hex cells (no DOM, no three.js): scaled Jacobian ramp, refinement level and
// cell origin palettes. Colours are 8-bit RGB triples.

/** Ramp stops for scaled Jacobian in [0, 1]: red (bad) -> orange -> yellow -> green (ideal). */
const SJ_STOPS = [
  [0.0, [215, 48, 39]],
  [0.25, [244, 109, 67]],
  [0.5, [253, 212, 90]],
  [0.75, [166, 217, 106]],
  [1.0, [26, 152, 80]],
];

/** Colour of inverted cells (scaled Jacobian <= 0). */
export const INVERTED_RGB = [142, 1, 82];

/** Categorical palette (refinement levels). */
export const LEVEL_RGB = [
  [78, 121, 167], [242, 142, 43], [89, 161, 79], [225, 87, 89], [176, 122, 161],
  [118, 183, 178], [237, 201, 72], [255, 157, 167], [156, 117, 95], [186, 176, 172],
];

/** Palette and names of HexMesh::origin values (core/types.h HexOrigin). */
export const ORIGIN_RGB = [[150, 170, 190], [240, 190, 90], [220, 95, 110]];
export const ORIGIN_NAMES = ['grid', 'core', 'buffer'];

/** Plain shading colour when no scalar is shown. */
export const PLAIN_RGB = [205, 212, 222];

/** RGB of a scaled Jacobian value (clamped to [0, 1]; <= 0 is the inverted colour). */
export function sjRgb(v) {
  if (!(v > 0)) return INVERTED_RGB;
  if (v >= 1) return SJ_STOPS[SJ_STOPS.length - 1][1];
  for (let i = 1; i < SJ_STOPS.length; i++) {
    const [t1, c1] = SJ_STOPS[i];
    if (v <= t1) {
      const [t0, c0] = SJ_STOPS[i - 1];
      const a = (v - t0) / (t1 - t0);
      return [0, 1, 2].map((k) => Math.round(c0[k] + a * (c1[k] - c0[k])));
    }
  }
  return SJ_STOPS[SJ_STOPS.length - 1][1];
}

/** CSS linear-gradient string of the scaled Jacobian ramp from 0 (left) to 1 (right). */
export function sjGradientCss() {
  const stops = SJ_STOPS.map(([t, c]) => `rgb(${c.join(',')}) ${t * 100}%`);
  return `linear-gradient(to right, ${stops.join(', ')})`;
}

/** RGB for any palette index (cycled). */
export function paletteRgb(palette, i) {
  return palette[((i % palette.length) + palette.length) % palette.length];
}

/**
 * Per-cell colours for a colour mode.
 * @param {'sj'|'level'|'origin'|'plain'} mode
 * @param {{cellCount:number, scaledJacobian?:Float32Array, level?:Uint8Array, origin?:Uint8Array}} cells
 * @returns {Uint8Array} 3 * #H
 */
export function cellColors(mode, cells) {
  const n = cells.cellCount;
  const out = new Uint8Array(n * 3);
  const src = pickSource(mode, cells, n);
  if (!src) {
    for (let c = 0; c < n * 3; c += 3) out.set(PLAIN_RGB, c);
    return out;
  }
  if (mode === 'sj') {
    const lut = sjLut();
    for (let c = 0; c < n; c++) {
      const v = src[c];
      const k = v > 0 ? Math.min(255, Math.round(v * 255)) * 3 : 256 * 3;
      out[c * 3] = lut[k]; out[c * 3 + 1] = lut[k + 1]; out[c * 3 + 2] = lut[k + 2];
    }
    return out;
  }
  const palette = mode === 'level' ? LEVEL_RGB : ORIGIN_RGB;
  for (let c = 0; c < n; c++) out.set(paletteRgb(palette, src[c]), c * 3);
  return out;
}

/** The array a mode colours by, or null when the mesh lacks it. */
function pickSource(mode, cells, n) {
  const map = { sj: cells.scaledJacobian, level: cells.level, origin: cells.origin };
  const a = map[mode];
  return a && a.length === n ? a : null;
}

let lutCache = null;

/** 256 ramp entries for SJ in [0,1] plus one inverted entry (index 256). */
function sjLut() {
  if (lutCache) return lutCache;
  lutCache = new Uint8Array(257 * 3);
  for (let i = 0; i < 256; i++) lutCache.set(sjRgb(Math.max(i, 0.5) / 255), i * 3);
  lutCache.set(INVERTED_RGB, 256 * 3);
  return lutCache;
}

/** Cells per value of a small-integer array (levels, origins). */
export function countValues(values) {
  const counts = [];
  if (!values) return counts;
  for (let i = 0; i < values.length; i++) counts[values[i]] = (counts[values[i]] || 0) + 1;
  for (let i = 0; i < counts.length; i++) counts[i] = counts[i] || 0;
  return counts;
}
