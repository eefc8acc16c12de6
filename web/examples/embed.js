// Embedding example: a third-party "CAD viewer" with its own three.js scene uses the public
// hexmesh JS API (web/lib/hexmesher.js) to mesh the part it shows, and adds the hex mesh's
// boundary quads (MeshArrays.boundaryQuads) to its scene. Nothing from web/viewer is used.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { STLLoader } from 'three/addons/loaders/STLLoader.js';
import { createHexMesher } from '../lib/hexmesher.js';

const PART_URL = '../samples/joint.stl';
const log = (t) => { document.getElementById('log').textContent = t; };

// --- the host application's own scene --------------------------------------------------
const container = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(window.devicePixelRatio);
container.append(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf3f4f6);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
camera.up.set(0, 0, 1);
camera.position.set(1.6, -2.2, 1.4);
scene.add(camera, new THREE.HemisphereLight(0xffffff, 0x888899, 1.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
camera.add(sun);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', render);
function render() { renderer.render(scene, camera); }
function resize() {
  renderer.setSize(container.clientWidth, container.clientHeight);
  camera.aspect = container.clientWidth / container.clientHeight;
  camera.updateProjectionMatrix();
  render();
}
new ResizeObserver(resize).observe(container);

// --- load the part as the host app normally would ----------------------------------------
const stlBytes = await (await fetch(PART_URL)).arrayBuffer();
const part = new THREE.Mesh(new STLLoader().parse(stlBytes),
  new THREE.MeshStandardMaterial({ color: 0x8899aa, metalness: 0.2, roughness: 0.6, transparent: true, opacity: 0.35 }));
scene.add(part);
document.getElementById('show-part').onchange = (e) => { part.visible = e.target.checked; render(); };

// --- hexmesh: mesh in a Web Worker, add the result to the host scene ----------------------
const mesher = await createHexMesher();
log('core ready');
const button = document.getElementById('mesh');
button.disabled = false;
button.onclick = async () => {
  button.disabled = true;
  try {
    const result = await meshWithWhatTheCoreHas(stlBytes);
    const stage = ['final', 'matched', 'core', 'grid'].find((s) => result.available[s] && result.meshes[s]);
    scene.add(boundaryMesh(result.meshes[stage]));
    log(`${stage} mesh: ${result.meshes[stage].hexes.length / 8} hexes, ` +
        `min scaled Jacobian ${result.report.quality?.min_scaled_jacobian?.toFixed(3)} — done`);
    render();
  } catch (e) {
    log(`error: ${e.message}`);
  } finally {
    button.disabled = false;
  }
};

/** Meshes to 'final'; a core without the later stages still returns the ones it has. */
async function meshWithWhatTheCoreHas(bytes) {
  try {
    return await mesher.mesh(bytes, {
      name: 'joint.stl',
      onProgress: ({ stage, fraction }) => log(`${stage} ${Math.round(fraction * 100)}%`),
    });
  } catch (e) {
    if (e.code === 'not_implemented' && e.partial) return e.partial;
    throw e;
  }
}

/** The hex mesh's outer quads (outward, counter-clockwise) as a three.js mesh with edges. */
function boundaryMesh(m) {
  const q = m.boundaryQuads;
  const index = [];
  for (let i = 0; i < q.length; i += 4) index.push(q[i], q[i + 1], q[i + 2], q[i], q[i + 2], q[i + 3]);
  const lines = [];
  for (let i = 0; i < q.length; i += 4) {
    for (let k = 0; k < 4; k++) lines.push(q[i + k], q[i + ((k + 1) & 3)]);
  }
  const position = new THREE.BufferAttribute(Float32Array.from(m.positions), 3);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', position);
  g.setIndex(index);
  g.computeVertexNormals();
  const group = new THREE.Group();
  group.add(new THREE.Mesh(g, new THREE.MeshLambertMaterial({
    color: 0xe0a050, polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1 })));
  const e = new THREE.BufferGeometry();
  e.setAttribute('position', position);
  e.setIndex(lines);
  group.add(new THREE.LineSegments(e, new THREE.LineBasicMaterial({ color: 0x333333 })));
  return group;
}
