// Benchmark of the viewer's visible-face extraction (web/viewer/faces.js) on a 1M-hex mesh
// (a 100^3 grid): time to find the boundary faces of the shown cells and build the render
// buffers (positions, normals, colours, triangle and wireframe index), plus wrapping them in
// a three.js BufferGeometry. Checks the face counts, and fails (exit 1) when the median
// full-mesh build takes 0.5 s or more.
// Usage: node tools/bench_faces.mjs [n=100] [reps=5]
import * as THREE from 'three';
import { visibleFaces, faceBuffers, cellCentroids, cellMask, regularGrid } from '../web/viewer/faces.js';
import { cellColors } from '../web/viewer/colors.js';

const n = Number(process.argv[2] || 100);
const reps = Number(process.argv[3] || 5);
const LIMIT_S = 0.5;

const { positions, hexes } = regularGrid(n, n, n);
const cellCount = hexes.length / 8, nodeCount = positions.length / 3;
const sj = new Float32Array(cellCount);
for (let c = 0; c < cellCount; c++) sj[c] = ((c * 2654435761) % 1000) / 1000;  // deterministic spread
const cells = { cellCount, scaledJacobian: sj };
const centroids = cellCentroids(positions, hexes);

/** One full build: mask -> visible faces -> colours -> render buffers -> BufferGeometry. */
function buildOnce(clip, filter) {
  const t0 = performance.now();
  const mask = clip || filter ? cellMask(centroids, sj, cellCount, clip, filter).mask : null;
  const faces = visibleFaces(hexes, nodeCount, mask);
  const t1 = performance.now();
  const b = faceBuffers(positions, hexes, faces, cellColors('sj', cells));
  const t2 = performance.now();
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(b.position, 3));
  g.setAttribute('normal', new THREE.BufferAttribute(b.normal, 3));
  g.setAttribute('color', new THREE.BufferAttribute(b.color, 3, true));
  g.setIndex(new THREE.BufferAttribute(b.index, 1));
  const t3 = performance.now();
  return { faces: faces.length, facesMs: t1 - t0, buffersMs: t2 - t1, geometryMs: t3 - t2, totalMs: t3 - t0 };
}

function median(xs) { const s = [...xs].sort((a, b) => a - b); return s[s.length >> 1]; }

function run(label, clip, filter, expectFaces) {
  const runs = [];
  for (let r = 0; r < reps; r++) runs.push(buildOnce(clip, filter));
  const faces = runs[0].faces;
  const ok = expectFaces === undefined || faces === expectFaces;
  const row = {
    case: label, cells: cellCount, faces, firstMs: +runs[0].totalMs.toFixed(1),
    medianMs: +median(runs.map((x) => x.totalMs)).toFixed(1),
    medianFacesMs: +median(runs.map((x) => x.facesMs)).toFixed(1),
    medianBuffersMs: +median(runs.map((x) => x.buffersMs)).toFixed(1),
    facesOk: ok,
  };
  console.log(`${label.padEnd(26)} faces ${String(faces).padStart(8)}${ok ? '' : ` (expected ${expectFaces})`}` +
    `  first ${row.firstMs.toFixed(0).padStart(5)} ms  median ${row.medianMs.toFixed(0).padStart(5)} ms` +
    `  (faces ${row.medianFacesMs.toFixed(0)} ms, buffers ${row.medianBuffersMs.toFixed(0)} ms)`);
  return row;
}

console.log(`visible faces of a ${n}^3 grid: ${cellCount.toLocaleString('en-US')} hexes, ${nodeCount.toLocaleString('en-US')} nodes, ${reps} reps`);
const half = Math.floor(n / 2);
const rows = [
  run('all cells', null, null, 6 * n * n),
  run('clip x <= half', { axis: 0, value: half + 0.4 }, null, 2 * (half * n * 2 + n * n)),
  run('filter SJ < 0.1 (~10%)', null, { maxSj: 0.1 }),
  run('clip + filter SJ < 0.5', { axis: 2, value: half + 0.4 }, { maxSj: 0.5 }),
];
const full = rows[0];
const pass = full.medianMs < LIMIT_S * 1000 && rows.every((r) => r.facesOk);
console.log(JSON.stringify({ bench: 'visible_faces', n, limitMs: LIMIT_S * 1000, pass, rows }));
console.log(pass ? `PASS: 1M-hex visible-face build median ${full.medianMs} ms < ${LIMIT_S * 1000} ms`
                 : `FAIL: median ${full.medianMs} ms (limit ${LIMIT_S * 1000} ms) or wrong face counts`);
process.exit(pass ? 0 : 1);
