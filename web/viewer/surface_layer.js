// The input surface (flat shaded, coloured by feature patch when features exist) and the
// features overlaid on it: curves (CL) as lines, corners (CV) as points.
import * as THREE from 'three';
import { LEVEL_RGB, paletteRgb } from './colors.js';

/**
 * Surface geometry, non-indexed so every triangle gets its own flat normal.
 * @param {{positions: Float64Array, triangles: Uint32Array}} surface
 * @param {Uint32Array|null} surfaceId #T patch id (features.surfaceId) or null
 */
export function surfaceGeometry(surface, surfaceId) {
  const t = surface.triangles, p = surface.positions;
  const n = t.length / 3;
  const position = new Float32Array(n * 9);
  const color = new Uint8Array(n * 9);
  for (let i = 0; i < n; i++) {
    for (let k = 0; k < 3; k++) {
      const v = t[i * 3 + k] * 3, o = i * 9 + k * 3;
      position[o] = p[v]; position[o + 1] = p[v + 1]; position[o + 2] = p[v + 2];
    }
    const rgb = surfaceId && surfaceId.length === n ? pastel(surfaceId[i]) : [196, 204, 216];
    for (let k = 0; k < 9; k += 3) color.set(rgb, i * 9 + k);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(position, 3));
  g.setAttribute('color', new THREE.BufferAttribute(color, 3, true));
  g.computeVertexNormals();
  g.computeBoundingBox();
  return g;
}

/** Light tint of the categorical palette so feature curves stay readable on top. */
function pastel(i) {
  return paletteRgb(LEVEL_RGB, i).map((c) => Math.round(c * 0.55 + 255 * 0.45));
}

/** Feature curves (polylines given by curvePoints/curveOffsets) as one LineSegments geometry. */
export function curveGeometry(features) {
  const pts = features.curvePoints, off = features.curveOffsets;
  const segs = [];
  for (let c = 0; c + 1 < off.length; c++) {
    for (let i = off[c]; i + 1 < off[c + 1]; i++) segs.push(i, i + 1);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(Float32Array.from(pts), 3));
  g.setIndex(segs);
  return g;
}

/**
 * Creates the surface layer in `parent`.
 * @returns {{setSurface(surface, features), setParts({surface, features}), setOpacity(a),
 *            setClipping(planes), clear()}}
 */
export function createSurfaceLayer(parent) {
  const group = new THREE.Group();
  group.name = 'surface';
  parent.add(group);
  const surfaceMaterial = new THREE.MeshLambertMaterial({
    vertexColors: true, side: THREE.DoubleSide,
    polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
  });
  const curveMaterial = new THREE.LineBasicMaterial({ color: 0x111111 });
  const cornerMaterial = new THREE.PointsMaterial({ color: 0xe8403a, size: 7, sizeAttenuation: false });
  const objs = { surface: null, curves: null, corners: null };
  const show = { surface: true, features: true };

  function clear() {
    for (const k of Object.keys(objs)) {
      if (objs[k]) { group.remove(objs[k]); objs[k].geometry.dispose(); objs[k] = null; }
    }
  }
  function apply() {
    if (objs.surface) objs.surface.visible = show.surface;
    if (objs.curves) objs.curves.visible = show.features;
    if (objs.corners) objs.corners.visible = show.features;
  }

  return {
    group,
    setSurface(surface, features) {
      clear();
      if (!surface) return;
      objs.surface = new THREE.Mesh(surfaceGeometry(surface, features && features.surfaceId), surfaceMaterial);
      group.add(objs.surface);
      if (features && features.curveOffsets && features.curveOffsets.length > 1) {
        objs.curves = new THREE.LineSegments(curveGeometry(features), curveMaterial);
        group.add(objs.curves);
      }
      if (features && features.corners && features.corners.length >= 3) {
        const g = new THREE.BufferGeometry();
        g.setAttribute('position', new THREE.BufferAttribute(Float32Array.from(features.corners), 3));
        objs.corners = new THREE.Points(g, cornerMaterial);
        group.add(objs.corners);
      }
      apply();
    },
    setParts(parts) { Object.assign(show, parts); apply(); },
    setOpacity(a) {
      surfaceMaterial.transparent = a < 1;
      surfaceMaterial.opacity = a;
      surfaceMaterial.depthWrite = a >= 1;
      surfaceMaterial.needsUpdate = true;
    },
    setClipping(planes) {
      for (const m of [surfaceMaterial, curveMaterial, cornerMaterial]) m.clippingPlanes = planes;
    },
    clear,
  };
}
