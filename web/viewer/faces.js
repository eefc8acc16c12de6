// Visible-face extraction for hexahedral meshes, free of DOM and three.js so it runs in a
// Web Worker and in node (tools/bench_faces.mjs).
//
// A face of a shown cell is visible when no other shown cell has the same four nodes. Faces
// are bucketed by their smallest node id (a counting sort, O(#faces)), and only faces in the
// same bucket are compared, on their three remaining node ids. Non-conforming neighbours
// (a coarse face against 9 fine ones in a 3-refinement grid) never match, so both sides are
// drawn; they are coplanar and hidden behind the outer surface unless clipped.

/** Hex faces with outward normals, VTK_HEXAHEDRON order (core/mesh/hex_topology.h). */
export const HEX_FACES = [
  [0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
  [2, 3, 7, 6], [1, 2, 6, 5], [3, 0, 4, 7],
];

const FACE_FLAT = Int32Array.from(HEX_FACES.flat());

// Work arrays reused between calls: fresh 24 MB arrays per call cost more in page faults
// and zeroing than the extraction itself.
const scratch = {};

/** An Int32Array of `length` from the reusable pool `name` (contents undefined). */
function work(name, length) {
  if (!scratch[name] || scratch[name].length < length) scratch[name] = new Int32Array(Math.ceil(length * 1.25));
  return scratch[name].subarray(0, length);
}

/**
 * Faces of the shown cells that are not shared with another shown cell.
 * @param {Uint32Array} hexes 8 * #H node ids
 * @param {number} nodeCount #N
 * @param {Uint8Array|null} mask #H, non-zero = shown; null = all shown
 * @returns {Int32Array} face codes, code = cell * 6 + local face (0..5, HEX_FACES order)
 */
export function visibleFaces(hexes, nodeCount, mask) {
  const cellCount = hexes.length >>> 3;
  const start = work('start', nodeCount + 2).fill(0);
  const fmin = faceMinima(hexes, cellCount, mask, start);
  for (let v = 2; v < start.length; v++) start[v] += start[v - 1];
  const bucket = work('bucket', start[nodeCount + 1]);
  for (let f = 0; f < fmin.length; f++) {
    const m = fmin[f];
    if (m >= 0) bucket[start[m + 1]++] = f;
  }
  return unpairedFaces(hexes, bucket, start, nodeCount);
}

/**
 * Smallest node id of every face (6 per cell, HEX_FACES order), -1 for hidden cells; also
 * counts the faces per smallest node into start[m + 2].
 */
function faceMinima(hexes, cellCount, mask, start) {
  const fmin = work('fmin', cellCount * 6);
  for (let c = 0, b = 0, f = 0; c < cellCount; c++, b += 8, f += 6) {
    if (mask && !mask[c]) {
      fmin[f] = fmin[f + 1] = fmin[f + 2] = fmin[f + 3] = fmin[f + 4] = fmin[f + 5] = -1;
      continue;
    }
    const n0 = hexes[b], n1 = hexes[b + 1], n2 = hexes[b + 2], n3 = hexes[b + 3];
    const n4 = hexes[b + 4], n5 = hexes[b + 5], n6 = hexes[b + 6], n7 = hexes[b + 7];
    const m01 = n0 < n1 ? n0 : n1, m23 = n2 < n3 ? n2 : n3;
    const m45 = n4 < n5 ? n4 : n5, m67 = n6 < n7 ? n6 : n7;
    const m04 = n0 < n4 ? n0 : n4, m15 = n1 < n5 ? n1 : n5;
    const m26 = n2 < n6 ? n2 : n6, m37 = n3 < n7 ? n3 : n7;
    const a0 = m01 < m23 ? m01 : m23, a1 = m45 < m67 ? m45 : m67;
    const a2 = m04 < m15 ? m04 : m15, a3 = m26 < m37 ? m26 : m37;
    const a4 = m15 < m26 ? m15 : m26, a5 = m37 < m04 ? m37 : m04;
    fmin[f] = a0; fmin[f + 1] = a1; fmin[f + 2] = a2; fmin[f + 3] = a3; fmin[f + 4] = a4; fmin[f + 5] = a5;
    start[a0 + 2]++; start[a1 + 2]++; start[a2 + 2]++; start[a3 + 2]++; start[a4 + 2]++; start[a5 + 2]++;
  }
  return fmin;
}

/** Walks the buckets (start[v]..start[v+1] after the fill pass) and keeps unmatched faces. */
function unpairedFaces(hexes, bucket, start, nodeCount) {
  const out = work('out', bucket.length);
  let outCount = 0;
  let cap = 64;
  let ka = new Float64Array(cap);
  let kb = new Float64Array(cap);
  let paired = new Uint8Array(cap);
  let lo = 0;
  for (let v = 0; v < nodeCount; v++) {
    const hi = start[v + 1];
    const k = hi - lo;
    if (k === 1) {
      out[outCount++] = bucket[lo];
    } else if (k > 1) {
      if (k > cap) {
        cap = k * 2;
        ka = new Float64Array(cap); kb = new Float64Array(cap); paired = new Uint8Array(cap);
      }
      for (let i = 0; i < k; i++) restKey(hexes, bucket[lo + i], v, ka, kb, i);
      paired.fill(0, 0, k);
      for (let i = 0; i < k; i++) {
        if (paired[i]) continue;
        for (let j = i + 1; j < k; j++) {
          if (!paired[j] && ka[i] === ka[j] && kb[i] === kb[j]) {
            paired[i] = 1; paired[j] = 1;
            break;
          }
        }
        if (!paired[i]) out[outCount++] = bucket[lo + i];
      }
    }
    lo = hi;
  }
  return out.slice(0, outCount);
}

/**
 * Key of a face besides its smallest node: the node opposite it (ka), and the two side
 * nodes as an unordered pair packed exactly into one double (kb). Together with the
 * smallest node they fix the node set.
 */
function restKey(hexes, code, v, ka, kb, i) {
  const c = (code / 6) | 0;
  const l4 = (code - c * 6) * 4;
  const b = c * 8;
  let t = 0;
  while (t < 3 && hexes[b + FACE_FLAT[l4 + t]] !== v) t++;
  ka[i] = hexes[b + FACE_FLAT[l4 + ((t + 2) & 3)]];
  const p = hexes[b + FACE_FLAT[l4 + ((t + 1) & 3)]];
  const q = hexes[b + FACE_FLAT[l4 + ((t + 3) & 3)]];
  kb[i] = p < q ? p * 4294967296 + q : q * 4294967296 + p;
}

/**
 * Per-cell centroids, used by the clipping plane.
 * @returns {Float32Array} 3 * #H
 */
export function cellCentroids(positions, hexes) {
  const cellCount = hexes.length >>> 3;
  const out = new Float32Array(cellCount * 3);
  for (let c = 0; c < cellCount; c++) {
    let x = 0, y = 0, z = 0;
    for (let k = c * 8, e = k + 8; k < e; k++) {
      const p = hexes[k] * 3;
      x += positions[p]; y += positions[p + 1]; z += positions[p + 2];
    }
    out[c * 3] = x * 0.125; out[c * 3 + 1] = y * 0.125; out[c * 3 + 2] = z * 0.125;
  }
  return out;
}

/**
 * Render buffers for a list of faces: 4 vertices per face (flat normals), two triangles and
 * four wireframe edges per face.
 * @param {Float64Array|Float32Array} positions 3 * #N
 * @param {Uint32Array} hexes 8 * #H
 * @param {Int32Array} faces codes from visibleFaces
 * @param {Uint8Array} cellRgb 3 * #H colour of each cell
 * @returns {{position: Float32Array, normal: Float32Array, color: Uint8Array,
 *            index: Uint32Array, lineIndex: Uint32Array, faceCell: Uint32Array}}
 */
export function faceBuffers(positions, hexes, faces, cellRgb) {
  const n = faces.length;
  const position = new Float32Array(n * 12);
  const normal = new Float32Array(n * 12);
  const color = new Uint8Array(n * 12);
  const faceCell = new Uint32Array(n);
  for (let f = 0; f < n; f++) {
    const code = faces[f];
    const c = (code / 6) | 0;
    const l4 = (code - c * 6) * 4;
    const o = f * 12;
    for (let t = 0; t < 4; t++) {
      const p = hexes[c * 8 + FACE_FLAT[l4 + t]] * 3;
      position[o + t * 3] = positions[p];
      position[o + t * 3 + 1] = positions[p + 1];
      position[o + t * 3 + 2] = positions[p + 2];
    }
    writeFaceNormal(position, normal, o);
    const r = cellRgb[c * 3], g = cellRgb[c * 3 + 1], bl = cellRgb[c * 3 + 2];
    for (let t = 0; t < 12; t += 3) { color[o + t] = r; color[o + t + 1] = g; color[o + t + 2] = bl; }
    faceCell[f] = c;
  }
  return { position, normal, color, index: quadIndex(n), lineIndex: quadLineIndex(n), faceCell };
}

/** Normal of the quad at position[o..o+11] from its diagonals, copied to its 4 vertices. */
function writeFaceNormal(position, normal, o) {
  const ax = position[o + 6] - position[o], ay = position[o + 7] - position[o + 1];
  const az = position[o + 8] - position[o + 2];
  const bx = position[o + 9] - position[o + 3], by = position[o + 10] - position[o + 4];
  const bz = position[o + 11] - position[o + 5];
  let nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
  const len = Math.hypot(nx, ny, nz) || 1;
  nx /= len; ny /= len; nz /= len;
  for (let t = 0; t < 12; t += 3) { normal[o + t] = nx; normal[o + t + 1] = ny; normal[o + t + 2] = nz; }
}

/** Two triangles (0 1 2)(0 2 3) per quad of 4 consecutive vertices. */
function quadIndex(n) {
  const index = new Uint32Array(n * 6);
  for (let f = 0, v = 0, o = 0; f < n; f++, v += 4, o += 6) {
    index[o] = v; index[o + 1] = v + 1; index[o + 2] = v + 2;
    index[o + 3] = v; index[o + 4] = v + 2; index[o + 5] = v + 3;
  }
  return index;
}

/** Four edges per quad as line-segment index pairs. */
function quadLineIndex(n) {
  const index = new Uint32Array(n * 8);
  for (let f = 0, v = 0, o = 0; f < n; f++, v += 4, o += 8) {
    index[o] = v; index[o + 1] = v + 1; index[o + 2] = v + 1; index[o + 3] = v + 2;
    index[o + 4] = v + 2; index[o + 5] = v + 3; index[o + 6] = v + 3; index[o + 7] = v;
  }
  return index;
}

/**
 * Which cells are shown: inside the clip half-space (centroid[axis] <= value, or > when
 * flipped) and, with a quality filter, scaled Jacobian below maxSj.
 * @returns {{mask: Uint8Array, shown: number}}
 */
export function cellMask(centroids, scaledJacobian, cellCount, clip, filter) {
  const mask = new Uint8Array(cellCount);
  let shown = 0;
  const axis = clip ? clip.axis : 0;
  const value = clip ? clip.value : 0;
  const flip = clip ? !!clip.flip : false;
  const useSj = !!(filter && scaledJacobian && scaledJacobian.length === cellCount);
  const maxSj = useSj ? filter.maxSj : 0;
  for (let c = 0; c < cellCount; c++) {
    if (clip) {
      const x = centroids[c * 3 + axis];
      if (flip ? x <= value : x > value) continue;
    }
    if (useSj && !(scaledJacobian[c] < maxSj)) continue;
    mask[c] = 1;
    shown++;
  }
  return { mask, shown };
}

/**
 * A regular nx*ny*nz hex grid on [0,nx]x[0,ny]x[0,nz] (bench and tests).
 * @returns {{positions: Float64Array, hexes: Uint32Array}}
 */
export function regularGrid(nx, ny, nz) {
  const px = nx + 1, py = ny + 1, pz = nz + 1;
  const positions = new Float64Array(px * py * pz * 3);
  for (let k = 0, o = 0; k < pz; k++)
    for (let j = 0; j < py; j++)
      for (let i = 0; i < px; i++, o += 3) { positions[o] = i; positions[o + 1] = j; positions[o + 2] = k; }
  const hexes = new Uint32Array(nx * ny * nz * 8);
  const id = (i, j, k) => (k * py + j) * px + i;
  for (let k = 0, o = 0; k < nz; k++)
    for (let j = 0; j < ny; j++)
      for (let i = 0; i < nx; i++, o += 8) {
        hexes[o] = id(i, j, k); hexes[o + 1] = id(i + 1, j, k);
        hexes[o + 2] = id(i + 1, j + 1, k); hexes[o + 3] = id(i, j + 1, k);
        hexes[o + 4] = id(i, j, k + 1); hexes[o + 5] = id(i + 1, j, k + 1);
        hexes[o + 6] = id(i + 1, j + 1, k + 1); hexes[o + 7] = id(i, j + 1, k + 1);
      }
  return { positions, hexes };
}
