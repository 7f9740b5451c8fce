// The report's 3D viewer: truth and prediction of a frame as point sets that
// can be toggled, turned (drag), panned (shift-drag) and zoomed (wheel), the
// prediction optionally coloured by its error. Needs three.min.js (global THREE).
// Each viewer marks its canvas with data-drawn = the points it drew.
(function () {
  'use strict';
  // Errors are counted on <body data-errors> (the browser test reads it).
  window.tulipErrors = 0;
  function countError() {
    window.tulipErrors += 1;
    if (document.body) document.body.dataset.errors = String(window.tulipErrors);
  }
  window.addEventListener('error', countError);
  const consoleError = console.error;
  console.error = function () {
    countError();
    consoleError.apply(console, arguments);
  };

  // Pixels of the drawing buffer that are not the background.
  function litPixels(renderer) {
    const gl = renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(4 * w * h);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    let lit = 0;
    for (let i = 0; i < px.length; i += 4)
      if (Math.abs(px[i] - 0x12) + Math.abs(px[i + 1] - 0x12) + Math.abs(px[i + 2] - 0x18) > 24) lit++;
    return lit;
  }

  // base64 -> typed array of the given constructor.
  function decode(b64, Type) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  // int16 centimetres -> float32 metres, as a geometry's positions.
  function geometry(b64) {
    const q = decode(b64, Int16Array);
    const pos = new Float32Array(q.length);
    for (let i = 0; i < q.length; i++) pos[i] = q[i] * 0.01;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    return g;
  }

  // Error in 0..255 (= 0..5 m) -> blue (small) .. yellow .. red (large).
  function errorColours(b64) {
    const e = decode(b64, Uint8Array);
    const c = new Float32Array(3 * e.length);
    for (let i = 0; i < e.length; i++) {
      const t = e[i] / 255;
      c[3 * i] = Math.min(1, 2 * t);
      c[3 * i + 1] = t < 0.5 ? 2 * t : 2 - 2 * t;
      c[3 * i + 2] = Math.max(0, 1 - 2 * t);
    }
    return new THREE.BufferAttribute(c, 3);
  }

  function viewer(id, cloud) {
    const canvas = document.getElementById(id);
    const renderer = new THREE.WebGLRenderer({canvas: canvas, preserveDrawingBuffer: true});
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(canvas.clientWidth, canvas.clientHeight, false);
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0x121218);
    const camera = new THREE.PerspectiveCamera(60, canvas.clientWidth / canvas.clientHeight, 0.1, 1000);
    camera.up.set(0, 0, 1);  // LiDAR frame: z up

    const truth = new THREE.Points(geometry(cloud.gt), new THREE.PointsMaterial({color: 0x00beff, size: 2, sizeAttenuation: false}));
    const predGeometry = geometry(cloud.pred);
    const errors = errorColours(cloud.err);
    const plain = new THREE.PointsMaterial({color: 0xff8c00, size: 2, sizeAttenuation: false});
    const coloured = new THREE.PointsMaterial({vertexColors: true, size: 2, sizeAttenuation: false});
    predGeometry.setAttribute('color', errors);
    const pred = new THREE.Points(predGeometry, plain);
    scene.add(truth);
    scene.add(pred);

    // Orbit around a target: azimuth, elevation, distance.
    const target = new THREE.Vector3(0, 0, 0);
    let azimuth = -Math.PI / 2, elevation = 0.6, distance = cloud.extent;
    function render() {
      camera.position.set(target.x + distance * Math.cos(elevation) * Math.cos(azimuth),
                          target.y + distance * Math.cos(elevation) * Math.sin(azimuth),
                          target.z + distance * Math.sin(elevation));
      camera.lookAt(target);
      renderer.render(scene, camera);
      let drawn = 0;
      if (truth.visible) drawn += truth.geometry.attributes.position.count;
      if (pred.visible) drawn += pred.geometry.attributes.position.count;
      canvas.dataset.drawn = String(drawn);
    }
    let drag = null;
    canvas.addEventListener('pointerdown', function (e) { drag = {x: e.clientX, y: e.clientY, pan: e.shiftKey}; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener('pointerup', function () { drag = null; });
    canvas.addEventListener('pointermove', function (e) {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.x = e.clientX, drag.y = e.clientY;
      if (drag.pan) {
        // Along the view's right vector (-sin, cos, 0) and up.
        const s = distance * 0.002;
        target.x += s * dx * Math.sin(azimuth);
        target.y -= s * dx * Math.cos(azimuth);
        target.z += s * dy;
      } else {
        azimuth -= dx * 0.01;
        elevation = Math.max(-1.5, Math.min(1.5, elevation + dy * 0.01));
      }
      render();
    });
    canvas.addEventListener('wheel', function (e) {
      e.preventDefault();
      distance = Math.max(1, Math.min(500, distance * Math.exp(e.deltaY * 0.001)));
      render();
    }, {passive: false});
    const panel = canvas.parentElement;
    panel.querySelector('.show-gt').addEventListener('change', function (e) { truth.visible = e.target.checked; render(); });
    panel.querySelector('.show-pred').addEventListener('change', function (e) { pred.visible = e.target.checked; render(); });
    panel.querySelector('.show-err').addEventListener('change', function (e) { pred.material = e.target.checked ? coloured : plain; render(); });
    render();
    canvas.dataset.lit = String(litPixels(renderer));
  }

  window.addEventListener('load', function () {
    const clouds = window.tulipClouds || {};
    for (const id in clouds) viewer(id, clouds[id]);
  });
})();
