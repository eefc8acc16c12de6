// One hex-mesh layer of the scene: the visible faces of its shown cells (flat normals,
// per-cell colours) plus wireframe edges, from faces.js buffers built in
// viewer/mesh_worker.js. The buffers are uploaded in slices: each slice of CHUNK_FACES
// faces is its own Mesh + LineSegments over subarray views of the big arrays, and slices
// are added a few per animation frame, so no single frame uploads more than about
// UPLOAD_BYTES to the GPU (a 700k-hex mesh is ~100 MB of vertex data; one upload of that
// blocks the main thread for seconds under a software rasteriser).
import * as THREE from 'three';

/** Faces per slice. Slices share one index buffer (4 consecutive vertices per face). */
export const CHUNK_FACES = 16384;
/** Upload budget per animation frame, in bytes of vertex data. */
export const UPLOAD_BYTES = 4 * 1024 * 1024;
const BYTES_PER_FACE = 4 * (12 + 12 + 3);  // position + normal (float32 x3) + colour (uint8 x3)

let sharedIndex = null, sharedLines = null;

/** The index buffers of one full slice (two triangles and four edges per quad), made once. */
function sliceIndices() {
  if (sharedIndex) return { index: sharedIndex, lines: sharedLines };
  const tri = new Uint32Array(CHUNK_FACES * 6), line = new Uint32Array(CHUNK_FACES * 8);
  for (let f = 0, v = 0; f < CHUNK_FACES; f++, v += 4) {
    tri.set([v, v + 1, v + 2, v, v + 2, v + 3], f * 6);
    line.set([v, v + 1, v + 1, v + 2, v + 2, v + 3, v + 3, v], f * 8);
  }
  sharedIndex = new THREE.BufferAttribute(tri, 1);
  sharedLines = new THREE.BufferAttribute(line, 1);
  return { index: sharedIndex, lines: sharedLines };
}

/**
 * Creates an empty layer added to `parent`.
 * @param {THREE.Object3D} parent
 * @param {string} name
 * @param {{requestRender: Function}} [ctx]  asked for a frame after each slice is added
 * @returns {{group: THREE.Group, update(buffers, sphere), setWireframe(bool), setOpacity(number),
 *            setVisible(bool), dispose(), faceCount(): number, pending(): boolean,
 *            materials(): THREE.Material[]}}
 */
export function createHexLayer(parent, name, ctx = null) {
  const group = new THREE.Group();
  group.name = name;
  parent.add(group);
  const faceMaterial = new THREE.MeshLambertMaterial({
    vertexColors: true, side: THREE.DoubleSide,
    polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
  });
  const lineMaterial = new THREE.LineBasicMaterial({ color: 0x141820, transparent: true, opacity: 0.55 });
  let slices = [], faces = 0, wire = true, queue = null, generation = 0;

  function clear() {
    generation++;
    queue = null;
    for (const { mesh, lines } of slices) {
      group.remove(mesh, lines);
      mesh.geometry.dispose();
      lines.geometry.dispose();
    }
    slices = [];
    faces = 0;
  }

  /** One slice: faces [a, b) of the buffers. */
  function addSlice(b, a, e, sphere) {
    const { index, lines: lineIndex } = sliceIndices();
    const geometry = new THREE.BufferGeometry();
    const position = new THREE.BufferAttribute(b.position.subarray(a * 12, e * 12), 3);
    geometry.setAttribute('position', position);
    geometry.setAttribute('normal', new THREE.BufferAttribute(b.normal.subarray(a * 12, e * 12), 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(b.color.subarray(a * 12, e * 12), 3, true));
    geometry.setIndex(index);
    geometry.setDrawRange(0, (e - a) * 6);
    geometry.boundingSphere = sphere;
    const mesh = new THREE.Mesh(geometry, faceMaterial);
    const lineGeometry = new THREE.BufferGeometry();
    lineGeometry.setAttribute('position', position);
    lineGeometry.setIndex(lineIndex);
    lineGeometry.setDrawRange(0, (e - a) * 8);
    lineGeometry.boundingSphere = sphere;
    const lines = new THREE.LineSegments(lineGeometry, lineMaterial);
    lines.visible = wire;
    group.add(mesh, lines);
    slices.push({ mesh, lines });
  }

  /** Adds slices up to the per-frame budget, then waits for the next frame. */
  function pump(gen) {
    if (gen !== generation || !queue) return;
    const perFrame = Math.max(1, Math.floor(UPLOAD_BYTES / (CHUNK_FACES * BYTES_PER_FACE)));
    for (let k = 0; k < perFrame && queue.next < queue.total; k++) {
      const a = queue.next, e = Math.min(queue.total, a + CHUNK_FACES);
      addSlice(queue.buffers, a, e, queue.sphere);
      queue.next = e;
    }
    if (ctx) ctx.requestRender();
    if (queue.next < queue.total) requestAnimationFrame(() => pump(gen));
    else queue = null;
  }

  return {
    group,
    /** Replaces the geometry with faceBuffers() output; `sphere` (optional) bounds it. */
    update(b, sphere) {
      clear();
      faces = b.faceCell.length;
      if (!faces) return;
      const s = sphere ? sphere.clone() : boundsOf(b.position);
      queue = { buffers: b, sphere: s, next: 0, total: faces };
      pump(generation);
    },
    setWireframe(v) { wire = v; for (const s of slices) s.lines.visible = v; },
    setOpacity(a) {
      faceMaterial.transparent = a < 1;
      faceMaterial.opacity = a;
      faceMaterial.depthWrite = a >= 1;
      faceMaterial.needsUpdate = true;
    },
    setVisible(v) { group.visible = v; },
    faceCount() { return faces; },
    /** The face and line materials (for compiling their shaders ahead of time). */
    materials() { return [faceMaterial, lineMaterial]; },
    /** True while slices are still waiting to be added. */
    pending() { return !!queue; },
    dispose() { clear(); parent.remove(group); faceMaterial.dispose(); lineMaterial.dispose(); },
  };
}

function boundsOf(position) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(position, 3));
  g.computeBoundingSphere();
  return g.boundingSphere;
}
