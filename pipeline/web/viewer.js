// The report's 3D comparison (docs/processing.md): the coarse and the enhanced mesh side by side
// under one orbit camera, split by a slider, with a headlight and the distance to the truth as
// vertex colours. Offline: three.js and its OrbitControls (Debian's libjs-three) are copied next
// to the report, the meshes come in meshes.js (window.M23_MESHES, written by the report step):
//   {scale, scale_label, camera: {position, target, up}, meshes: [{name, positions, indices, errors}]}
// with positions (float32 x, y, z), indices (uint32) and errors (float32 per vertex, optional) as
// base64. window.M23_VIEWER says what was drawn, for the tests.
'use strict';

(function () {
  const root = document.getElementById('viewer');
  if (!root) return;
  const data = window.M23_MESHES;
  if (!window.THREE || !THREE.OrbitControls || !data || !data.meshes || data.meshes.length === 0) {
    root.querySelector('.viewer-status').textContent =
        'The 3D viewer could not start: ' + (!window.THREE ? 'three.js (js/three.min.js) did not load' :
                                           !THREE.OrbitControls ? 'js/OrbitControls.js did not load' :
                                                                  'no meshes (meshes.js)');
    return;
  }

  function decode(base64, Type) {
    const text = atob(base64);
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; ++i) bytes[i] = text.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  // Error to colour: blue at 0, through cyan, green and yellow, to red at the scale and above.
  const kStops = [[0.15, 0.25, 0.85], [0.1, 0.75, 0.9], [0.2, 0.8, 0.3], [0.95, 0.85, 0.2], [0.85, 0.15, 0.1]];
  function heat(t) {
    const x = Math.min(Math.max(t, 0), 1) * (kStops.length - 1);
    const i = Math.min(Math.floor(x), kStops.length - 2);
    const f = x - i;
    return kStops[i].map((a, k) => a + f * (kStops[i + 1][k] - a));
  }

  const grey = [0.78, 0.78, 0.76];
  const models = data.meshes.map((mesh) => {
    const geometry = new THREE.BufferGeometry();
    const positions = decode(mesh.positions, Float32Array);
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    geometry.setIndex(new THREE.BufferAttribute(decode(mesh.indices, Uint32Array), 1));
    geometry.computeVertexNormals();
    const count = positions.length / 3;
    const errors = mesh.errors ? decode(mesh.errors, Float32Array) : null;
    const heatColours = new Float32Array(count * 3);
    const greyColours = new Float32Array(count * 3);
    for (let v = 0; v < count; ++v) {
      const c = errors ? heat(errors[v] / data.scale) : grey;
      heatColours.set(c, 3 * v);
      greyColours.set(grey, 3 * v);
    }
    geometry.setAttribute('color', new THREE.BufferAttribute(errors ? heatColours.slice() : greyColours.slice(), 3));
    const material = new THREE.MeshPhongMaterial({vertexColors: THREE.VertexColors, shininess: 25,
                                                  specular: new THREE.Color(0.12, 0.12, 0.12)});
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0x161616);
    scene.add(new THREE.Mesh(geometry, material));
    scene.add(new THREE.AmbientLight(0xffffff, 0.18));
    const headlight = new THREE.DirectionalLight(0xffffff, 0.9);
    scene.add(headlight);
    scene.add(headlight.target);
    return {name: mesh.name, scene, geometry, headlight, heatColours, greyColours, hasErrors: !!errors};
  });

  const canvas = root.querySelector('canvas');
  const renderer = new THREE.WebGLRenderer({canvas, antialias: true, preserveDrawingBuffer: true});
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const width = canvas.clientWidth || 900;
  const height = canvas.clientHeight || 600;
  renderer.setSize(width, height, false);

  const camera = new THREE.PerspectiveCamera(30, width / height, 1e-3, 1e3);
  const target = new THREE.Vector3().fromArray(data.camera.target);
  camera.position.fromArray(data.camera.position);
  camera.up.fromArray(data.camera.up);
  const distance = camera.position.distanceTo(target);
  camera.near = distance / 100;
  camera.far = distance * 100;
  camera.updateProjectionMatrix();
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(target);
  controls.update();

  const split = root.querySelector('input.split');
  const divider = root.querySelector('.divider');
  const heatToggle = root.querySelector('input.heat');
  const state = {frames: 0, ready: false, meshes: models.map((m) => m.name), split: 0.5};
  window.M23_VIEWER = state;

  function render() {
    const fraction = models.length > 1 ? Number(split.value) / 100 : 1;
    state.split = fraction;
    const cut = Math.round(fraction * width);
    renderer.setScissorTest(true);
    models.forEach((model, i) => {
      const left = i === 0 ? 0 : cut;
      const right = i === 0 ? cut : width;
      if (right <= left) return;
      model.headlight.position.copy(camera.position);
      model.headlight.target.position.copy(controls.target);
      renderer.setViewport(0, 0, width, height);
      renderer.setScissor(left, 0, right - left, height);
      renderer.render(model.scene, camera);
    });
    renderer.setScissorTest(false);
    if (divider) divider.style.left = (100 * fraction) + '%';
    state.frames += 1;
    state.ready = true;
  }

  controls.addEventListener('change', render);
  if (split) split.addEventListener('input', render);
  if (heatToggle) {
    heatToggle.addEventListener('change', () => {
      for (const model of models) {
        const colours = heatToggle.checked && model.hasErrors ? model.heatColours : model.greyColours;
        model.geometry.attributes.color.array.set(colours);
        model.geometry.attributes.color.needsUpdate = true;
      }
      render();
    });
  }
  root.querySelector('.viewer-status').textContent =
      'drag to turn, wheel to zoom, right-drag to move; the slider splits ' + models.map((m) => m.name).join(' | ');
  render();
})();
