// The viewer: scene + input surface layer + one hex layer per stage, with the visible-face
// buffers built in a module worker (mesh_worker.js). Owns the view state (which layers are
// shown, clip plane, quality filter, colour mode) and rebuilds only what a change affects.
import * as THREE from 'three';
import { createScene } from './scene.js';
import { createHexLayer } from './hex_layer.js';
import { createSurfaceLayer } from './surface_layer.js';

export const HEX_STAGES = ['grid', 'core', 'matched', 'final'];

/**
 * @param {HTMLElement} container
 * @param {{onChange?: Function}} hooks onChange(viewer) after a layer was rebuilt
 */
export function createViewer(container, hooks = {}) {
  const ctx = createScene(container);
  const surface = createSurfaceLayer(ctx.root);
  const layers = new Map(HEX_STAGES.map((s) => [s, createHexLayer(ctx.root, s, ctx)]));
  const worker = new Worker(new URL('./mesh_worker.js', import.meta.url), { type: 'module' });
  const state = {
    visible: { surface: false, features: false, grid: false, core: false, matched: false, final: false },
    clip: { on: false, axis: 0, t: 0.5, flip: false },
    filter: { on: false, maxSj: 0.5 },
    colorMode: 'sj',
    bbox: null,
  };
  const infos = new Map();       // stage -> info from the worker
  const builds = new Map();      // stage -> {faceCount, shownCells, ms}
  const jobs = new Map();        // stage -> {busy, again, dirty}
  let generation = 0, nextId = 1;
  let infoWaiters = null;

  warmShaders(ctx, [...layers.values()]);
  worker.onmessage = (e) => onWorkerMessage(e.data);
  worker.onerror = (e) => console.error('viewer worker', e.message);

  function onWorkerMessage(msg) {
    if (msg.generation !== undefined && msg.generation !== generation) return;
    if (msg.type === 'info') {
      infos.set(msg.stage, msg);
      if (infoWaiters && infos.size >= infoWaiters.count) { infoWaiters.resolve(); infoWaiters = null; }
    } else if (msg.type === 'built') {
      if (msg.gen !== generation) return;
      const job = jobs.get(msg.stage);
      const t0 = performance.now();
      layers.get(msg.stage).update(msg.buffers, sphereOf(infos.get(msg.stage).bbox));
      builds.set(msg.stage, { faceCount: msg.faceCount, shownCells: msg.shownCells, ms: msg.ms,
                              applyMs: performance.now() - t0 });
      ctx.requestRender();
      if (hooks.onChange) hooks.onChange(api);
      if (job) { job.busy = false; if (job.again) { job.again = false; build(msg.stage); } }
    } else if (msg.type === 'error') {
      console.error('viewer worker:', msg.message);
      const job = msg.gen === generation ? jobs.get(msg.stage) : null;
      if (job) job.busy = false;
    }
  }

  /** Sends a build request for a stage, or queues one behind the build in flight. */
  function build(stage) {
    if (!infos.has(stage)) return;
    let job = jobs.get(stage);
    if (!job) { job = { busy: false, again: false, dirty: true }; jobs.set(stage, job); }
    if (!state.visible[stage]) { job.dirty = true; return; }
    if (job.busy) { job.again = true; return; }
    job.busy = true;
    job.dirty = false;
    worker.postMessage({
      type: 'build', id: nextId++, gen: generation, stage,
      clip: clipSpec(), filter: state.filter.on ? { maxSj: state.filter.maxSj } : null,
      colorMode: state.colorMode,
    });
  }

  function rebuildAll() {
    for (const s of HEX_STAGES) {
      if (!infos.has(s)) continue;
      if (state.visible[s]) build(s); else { const j = jobs.get(s); if (j) j.dirty = true; }
    }
  }

  function clipSpec() {
    if (!state.clip.on || !state.bbox) return null;
    return { axis: state.clip.axis, value: clipValue(), flip: state.clip.flip };
  }

  function clipValue() {
    const [lo, hi] = state.bbox, a = state.clip.axis;
    return lo[a] + state.clip.t * (hi[a] - lo[a]);
  }

  function applySurfaceClip() {
    if (!state.clip.on || !state.bbox) { surface.setClipping(null); return; }
    const n = new THREE.Vector3();
    n.setComponent(state.clip.axis, state.clip.flip ? 1 : -1);
    const v = clipValue();
    surface.setClipping([new THREE.Plane(n, state.clip.flip ? -v : v)]);
  }

  function applyVisibility() {
    const anyHex = HEX_STAGES.some((s) => state.visible[s] && infos.has(s));
    // With the quality filter on, the surface is drawn as a ghost for context.
    const ghost = state.filter.on && anyHex;
    surface.setParts({ surface: state.visible.surface || ghost, features: state.visible.features });
    surface.setOpacity(ghost ? 0.15 : (anyHex ? 0.35 : 1));
    for (const [s, layer] of layers) {
      layer.setVisible(!!state.visible[s] && infos.has(s));
      const job = jobs.get(s);
      if (state.visible[s] && job && job.dirty) build(s);
    }
    ctx.requestRender();
  }

  const api = {
    ctx,
    state,
    /**
     * Shows a new result: surface + features now, hex meshes once the worker indexed them.
     * Mesh arrays are transferred to the worker (the caller's copies become empty).
     * @returns {Promise<void>} resolves when every stage's info arrived
     */
    setModel({ surface: surf, features, meshes }) {
      generation++;
      infos.clear(); builds.clear(); jobs.clear();
      for (const layer of layers.values()) layer.update(emptyBuffers());
      surface.setSurface(surf, features);
      state.bbox = surf && surf.positions.length ? boxOf(surf.positions) : null;
      worker.postMessage({ type: 'clear' });
      const list = HEX_STAGES.filter((s) => meshes && meshes[s] && meshes[s].hexes && meshes[s].hexes.length);
      const done = new Promise((resolve) => {
        if (!list.length) resolve(); else infoWaiters = { count: list.length, resolve };
      });
      postMeshes(list.map((s) => [s, meshes[s]]));
      return done.then(() => {
        if (!state.bbox && infos.size) state.bbox = infos.values().next().value.bbox;
        for (const s of list) jobs.set(s, { busy: false, again: false, dirty: true });
        applySurfaceClip();
        applyVisibility();
      });
    },
    setVisible(name, v) { state.visible[name] = v; applyVisibility(); },
    setClip(c) { Object.assign(state.clip, c); applySurfaceClip(); rebuildAll(); ctx.requestRender(); },
    setFilter(f) { Object.assign(state.filter, f); applyVisibility(); rebuildAll(); },
    setColorMode(m) { state.colorMode = m; rebuildAll(); },
    setWireframe(v) { for (const l of layers.values()) l.setWireframe(v); ctx.requestRender(); },
    setAxes(v) { ctx.setAxesVisible(v); },
    /** Frames the surface and every shown hex stage. */
    fit() {
      const boxes = [state.bbox, ...HEX_STAGES.filter((s) => state.visible[s] && infos.has(s)).map((s) => infos.get(s).bbox)];
      ctx.fit(unionBox(boxes.filter(Boolean)));
    },
    clipValue() { return state.bbox ? clipValue() : null; },
    info(stage) { return infos.get(stage) || null; },
    build(stage) { return builds.get(stage) || null; },
    hasStage(stage) { return infos.has(stage); },
    /** True while a face build is in flight or its slices are still being uploaded. */
    busy() { return [...jobs.values()].some((j) => j.busy) || [...layers.values()].some((l) => l.pending()); },
  };

  function postMeshes(list) {
    const transfer = new Set();
    const payload = list.map(([stage, m]) => {
      for (const a of [m.positions, m.hexes, m.level, m.origin, m.scaledJacobian]) {
        if (a && a.buffer && a.buffer.byteLength) transfer.add(a.buffer);
      }
      return { stage, positions: m.positions, hexes: m.hexes, level: m.level, origin: m.origin, scaledJacobian: m.scaledJacobian };
    });
    worker.postMessage({ type: 'setMany', generation, meshes: payload }, [...transfer]);
  }

  return api;
}

/**
 * Compiles the hex layers' shader programs at start-up, without blocking: a one-quad
 * stand-in per material is compiled with compileAsync (KHR_parallel_shader_compile), then
 * removed. Otherwise the first frame that draws a mesh waits for the program link on the
 * main thread (0.7 s measured under SwiftShader, right after a 700k-hex run).
 */
function warmShaders(ctx, layers) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array([0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0]), 3));
  geometry.setAttribute('normal', new THREE.BufferAttribute(new Float32Array([0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1]), 3));
  geometry.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(12).fill(200), 3, true));
  geometry.setIndex([0, 1, 2, 0, 2, 3]);
  const group = new THREE.Group();
  for (const layer of layers) {
    const [face, line] = layer.materials();
    group.add(new THREE.Mesh(geometry, face), new THREE.LineSegments(geometry, line));
  }
  ctx.scene.add(group);
  const done = () => { ctx.scene.remove(group); geometry.dispose(); ctx.requestRender(); };
  ctx.renderer.compileAsync(ctx.scene, ctx.camera).then(done, done);
}

/** Bounding sphere of a [[lo],[hi]] box (saves a pass over every vertex on the main thread). */
function sphereOf(box) {
  const lo = new THREE.Vector3(...box[0]), hi = new THREE.Vector3(...box[1]);
  return new THREE.Sphere(lo.clone().add(hi).multiplyScalar(0.5), hi.distanceTo(lo) * 0.5);
}

function unionBox(boxes) {
  if (!boxes.length) return null;
  const lo = [0, 1, 2].map((k) => Math.min(...boxes.map((b) => b[0][k])));
  const hi = [0, 1, 2].map((k) => Math.max(...boxes.map((b) => b[1][k])));
  return [lo, hi];
}

function emptyBuffers() {
  return {
    position: new Float32Array(0), normal: new Float32Array(0), color: new Uint8Array(0),
    index: new Uint32Array(0), lineIndex: new Uint32Array(0), faceCell: new Uint32Array(0),
  };
}

function boxOf(p) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < p.length; i += 3) {
    for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[i + k]); hi[k] = Math.max(hi[k], p[i + k]); }
  }
  return [lo, hi];
}
