// One hex-mesh layer of the scene: the visible faces of its shown cells as ONE indexed
// BufferGeometry (flat normals, per-cell colours) plus wireframe edges sharing the same
// position buffer. Buffers come from faces.js (built in viewer/mesh_worker.js).
import * as THREE from 'three';

/**
 * Creates an empty layer added to `parent`.
 * @returns {{group: THREE.Group, update(buffers), setWireframe(bool), setOpacity(number),
 *            setVisible(bool), dispose(), faceCount(): number}}
 */
export function createHexLayer(parent, name) {
  const group = new THREE.Group();
  group.name = name;
  parent.add(group);
  const faceMaterial = new THREE.MeshLambertMaterial({
    vertexColors: true, side: THREE.DoubleSide,
    polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
  });
  const lineMaterial = new THREE.LineBasicMaterial({ color: 0x141820, transparent: true, opacity: 0.55 });
  let mesh = null, lines = null, faces = 0, wire = true;

  function clear() {
    if (mesh) { group.remove(mesh); mesh.geometry.dispose(); }
    if (lines) { group.remove(lines); lines.geometry.dispose(); }
    mesh = lines = null;
    faces = 0;
  }

  return {
    group,
    /** Replaces the geometry with faceBuffers() output; `sphere` (optional) bounds it. */
    update(b, sphere) {
      clear();
      const geometry = new THREE.BufferGeometry();
      const position = new THREE.BufferAttribute(b.position, 3);
      geometry.setAttribute('position', position);
      geometry.setAttribute('normal', new THREE.BufferAttribute(b.normal, 3));
      geometry.setAttribute('color', new THREE.BufferAttribute(b.color, 3, true));
      geometry.setIndex(new THREE.BufferAttribute(b.index, 1));
      if (sphere) geometry.boundingSphere = sphere.clone(); else geometry.computeBoundingSphere();
      mesh = new THREE.Mesh(geometry, faceMaterial);
      const lineGeometry = new THREE.BufferGeometry();
      lineGeometry.setAttribute('position', position);
      lineGeometry.setIndex(new THREE.BufferAttribute(b.lineIndex, 1));
      lineGeometry.boundingSphere = geometry.boundingSphere;
      lines = new THREE.LineSegments(lineGeometry, lineMaterial);
      lines.visible = wire;
      group.add(mesh, lines);
      faces = b.faceCell.length;
    },
    setWireframe(v) { wire = v; if (lines) lines.visible = v; },
    setOpacity(a) {
      faceMaterial.transparent = a < 1;
      faceMaterial.opacity = a;
      faceMaterial.depthWrite = a >= 1;
      faceMaterial.needsUpdate = true;
    },
    setVisible(v) { group.visible = v; },
    faceCount() { return faces; },
    dispose() { clear(); parent.remove(group); faceMaterial.dispose(); lineMaterial.dispose(); },
  };
}
