// Module worker that owns the hex meshes shown in the viewer and builds their render buffers
// (visible faces of the shown cells, colours, wireframe) off the main thread.
//
// main -> worker: {type:'set', generation, stage, positions, hexes, level, origin, scaledJacobian}
//                 {type:'setMany', generation, meshes: [{stage, positions, ...}]}
//                 {type:'clear'}
//                 {type:'build', id, stage, clip: {axis, value, flip}|null,
//                  filter: {maxSj}|null, colorMode: 'sj'|'level'|'origin'|'plain'}
// worker -> main: {type:'info', stage, cellCount, nodeCount, bbox, levelCounts, originCounts,
//                  sjMin, sjMax}
//                 {type:'built', id, stage, shownCells, faceCount, ms, buffers}
//                 {type:'error', id, message}
import { visibleFaces, cellCentroids, cellMask, faceBuffers } from './faces.js';
import { cellColors, countValues } from './colors.js';

const meshes = new Map();

self.onmessage = (e) => {
  const msg = e.data;
  try {
    if (msg.type === 'set') onSet(msg, msg.generation);
    else if (msg.type === 'setMany') msg.meshes.forEach((m) => onSet(m, msg.generation));
    else if (msg.type === 'clear') meshes.clear();
    else if (msg.type === 'build') onBuild(msg);
  } catch (err) {
    self.postMessage({ type: 'error', id: msg.id, gen: msg.gen, stage: msg.stage, message: String(err && err.message || err) });
  }
};

/** Stores one stage's mesh and reports its bounding box and per-level counts. */
function onSet(msg, generation) {
  const m = {
    positions: msg.positions, hexes: msg.hexes, level: msg.level, origin: msg.origin,
    scaledJacobian: msg.scaledJacobian,
    cellCount: msg.hexes.length >>> 3, nodeCount: msg.positions.length / 3,
  };
  m.centroids = cellCentroids(m.positions, m.hexes);
  m.bbox = boundingBox(m.positions);
  meshes.set(msg.stage, m);
  self.postMessage({
    type: 'info', generation, stage: msg.stage, cellCount: m.cellCount, nodeCount: m.nodeCount, bbox: m.bbox,
    levelCounts: countValues(m.level), originCounts: countValues(m.origin), ...sjRange(m.scaledJacobian),
  });
}

/** Builds the render buffers of the shown cells and transfers them back. */
function onBuild(msg) {
  const m = meshes.get(msg.stage);
  if (!m) throw new Error(`no mesh for stage ${msg.stage}`);
  const t0 = performance.now();
  const needMask = msg.clip || msg.filter;
  const { mask, shown } = needMask
    ? cellMask(m.centroids, m.scaledJacobian, m.cellCount, msg.clip, msg.filter)
    : { mask: null, shown: m.cellCount };
  const faces = visibleFaces(m.hexes, m.nodeCount, mask);
  const rgb = cellColors(msg.colorMode, m);
  const buffers = faceBuffers(m.positions, m.hexes, faces, rgb);
  const ms = performance.now() - t0;
  self.postMessage(
    { type: 'built', id: msg.id, gen: msg.gen, stage: msg.stage, shownCells: shown, faceCount: faces.length, ms, buffers },
    Object.values(buffers).map((a) => a.buffer));
}

/** Smallest and largest scaled Jacobian, ignoring non-finite entries. */
function sjRange(sj) {
  let lo = Infinity, hi = -Infinity;
  if (sj) for (let i = 0; i < sj.length; i++) { const v = sj[i]; if (v < lo) lo = v; if (v > hi) hi = v; }
  return { sjMin: lo, sjMax: hi };
}

/** [[minx,miny,minz],[maxx,maxy,maxz]] of a 3*N coordinate array. */
function boundingBox(p) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < p.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      const v = p[i + k];
      if (v < lo[k]) lo[k] = v;
      if (v > hi[k]) hi[k] = v;
    }
  }
  return [lo, hi];
}
