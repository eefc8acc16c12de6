// three.js scene of the viewer: renderer, camera, orbit controls, lights, orientation gizmo,
// fit-to-view, and render-on-demand (nothing is drawn while nothing changes, so meshing in
// the worker never competes with a render loop on the main thread).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { ViewHelper } from 'three/addons/helpers/ViewHelper.js';

/**
 * Creates the viewer inside `container` (which it fills).
 * @returns {{scene, camera, renderer, controls, root: THREE.Group, requestRender: Function,
 *            fit: Function, setAxesVisible: Function, setBackground: Function, stats: Function}}
 */
export function createScene(container, { preserveDrawingBuffer = false } = {}) {
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.localClippingEnabled = true;
  renderer.autoClear = false;
  // Shader error checks read the program log synchronously, which stalls the main thread
  // until the GPU process caught up (seconds with a software rasteriser).
  renderer.debug.checkShaderErrors = false;
  container.appendChild(renderer.domElement);
  renderer.domElement.classList.add('viewer-canvas');

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1b1f27);
  const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
  camera.position.set(2, -3, 2);
  camera.up.set(0, 0, 1);
  scene.add(camera);
  addLights(scene, camera);

  const root = new THREE.Group();
  scene.add(root);
  const axes = new THREE.AxesHelper(1);
  axes.visible = false;
  scene.add(axes);

  const controls = new OrbitControls(camera, renderer.domElement);
  const gizmo = new ViewHelper(camera, renderer.domElement);
  gizmo.location.left = 8;
  gizmo.location.bottom = 8;
  gizmo.location.right = null;
  let lastTick = performance.now();
  const tick = () => { const now = performance.now(); const d = (now - lastTick) / 1000; lastTick = now; return d; };
  let pending = false;

  const frameTimes = [];
  function draw() {
    const t0 = performance.now();
    pending = false;
    if (gizmo.animating) {
      gizmo.update(Math.min(tick(), 0.1));
      requestRender();
    }
    renderer.clear();
    renderer.render(scene, camera);
    gizmo.render(renderer);
    frameTimes.push(performance.now() - t0);
    if (frameTimes.length > 20) frameTimes.shift();
  }

  function requestRender() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(draw);
  }

  controls.addEventListener('change', requestRender);
  renderer.domElement.addEventListener('pointerup', (e) => {
    if (gizmo.handleClick(e)) { tick(); requestRender(); }
  });
  const resize = () => {
    const w = Math.max(container.clientWidth, 1), h = Math.max(container.clientHeight, 1);
    renderer.setSize(w, h, false);
    renderer.domElement.style.width = '100%';
    renderer.domElement.style.height = '100%';
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    requestRender();
  };
  new ResizeObserver(resize).observe(container);
  resize();

  /** Frames a box ([[x,y,z],[x,y,z]]) from the current view direction. */
  function fit(box) {
    if (!box) return;
    const lo = new THREE.Vector3(...box[0]), hi = new THREE.Vector3(...box[1]);
    const center = lo.clone().add(hi).multiplyScalar(0.5);
    const radius = Math.max(hi.clone().sub(lo).length() * 0.5, 1e-9);
    const dir = camera.position.clone().sub(controls.target).normalize();
    if (!isFinite(dir.x) || dir.lengthSq() === 0) dir.set(0.6, -0.9, 0.55).normalize();
    const dist = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov * 0.5)) * 1.05;
    controls.target.copy(center);
    camera.position.copy(center).addScaledVector(dir, dist);
    camera.near = dist / 100;
    camera.far = dist * 100;
    camera.updateProjectionMatrix();
    gizmo.center.copy(center);
    axes.position.copy(lo);
    axes.scale.setScalar(radius * 0.6);
    controls.update();
    requestRender();
  }

  return {
    scene, camera, renderer, controls, root, requestRender, fit,
    setAxesVisible(v) { axes.visible = v; requestRender(); },
    stats() {
      return { ...renderer.info.render, geometries: renderer.info.memory.geometries, frameMs: [...frameTimes] };
    },
  };
}

/** A head light that follows the camera plus a soft hemisphere fill. */
function addLights(scene, camera) {
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444455, 1.1));
  const head = new THREE.DirectionalLight(0xffffff, 1.6);
  head.position.set(0.3, 0.5, 1);
  camera.add(head);
  camera.add(head.target);
  head.target.position.set(0, 0, -1);
}
