// pdt viewer: the layers of a pdt Scene (see pdt/viz/scene.py), drawn with three.js.
// Loaded by the bootstrap in the HTML page written by pdt.viz.viewer.view(); `start(data)` gets
// the page's JSON payload. Everything runs from the page itself: no network.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// ---------------------------------------------------------------------------------------------
// payload decoding

function bytes(b64) {
  const bin = atob(b64);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

function arr(enc) {
  if (!enc) return null;
  const b = bytes(enc.b64);
  if (enc.dtype === 'f32') return new Float32Array(b.buffer, 0, b.length / 4);
  if (enc.dtype === 'u32') return new Uint32Array(b.buffer, 0, b.length / 4);
  if (enc.dtype === 'u8') return b;
  throw new Error('unknown array dtype ' + enc.dtype);
}

function rgbColors(u8) {  // (N*3) uint8 -> Float32 in [0, 1], linear
  const out = new Float32Array(u8.length);
  const c = new THREE.Color();
  for (let i = 0; i < u8.length; i += 3) {
    c.setRGB(u8[i] / 255, u8[i + 1] / 255, u8[i + 2] / 255, THREE.SRGBColorSpace);
    out[i] = c.r; out[i + 1] = c.g; out[i + 2] = c.b;
  }
  return out;
}

function uniformColors(n, rgb) {
  const out = new Float32Array(n * 3);
  const c = new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.SRGBColorSpace);
  for (let i = 0; i < n; i++) { out[3 * i] = c.r; out[3 * i + 1] = c.g; out[3 * i + 2] = c.b; }
  return out;
}

function srgb(rgb) { return new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.SRGBColorSpace); }

// ---------------------------------------------------------------------------------------------
// drawables

// round, lightly shaded dots whose size is in world units (per-point multipliers in `psize`)
function dotMaterial(xray) {
  return new THREE.ShaderMaterial({
    uniforms: { scale: { value: 1.0 }, radius: { value: 0.01 } },
    vertexShader: `
      attribute float psize;
      attribute vec3 pcolor;
      uniform float scale;
      uniform float radius;
      varying vec3 vColor;
      void main() {
        vColor = pcolor;
        vec4 mv = modelViewMatrix * vec4(position, 1.0);
        gl_Position = projectionMatrix * mv;
        gl_PointSize = max(2.0, 2.0 * radius * psize * scale / max(-mv.z, 1e-6));
      }`,
    fragmentShader: `
      varying vec3 vColor;
      void main() {
        vec2 d = gl_PointCoord * 2.0 - 1.0;
        float r2 = dot(d, d);
        if (r2 > 1.0) discard;
        float shade = 0.55 + 0.45 * sqrt(1.0 - r2) - 0.15 * d.y;
        gl_FragColor = vec4(vColor * shade, 1.0);
        #include <colorspace_fragment>
      }`,
    depthTest: !xray,
    transparent: false,
  });
}

function dots(points, colors, sizes, radius, xray) {
  const n = points.length / 3;
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(points, 3));
  g.setAttribute('pcolor', new THREE.BufferAttribute(colors, 3));
  g.setAttribute('psize', new THREE.BufferAttribute(sizes || new Float32Array(n).fill(1), 1));
  g.computeBoundingSphere();
  const m = dotMaterial(xray);
  m.uniforms.radius.value = radius;
  const obj = new THREE.Points(g, m);
  obj.frustumCulled = false;
  if (xray) obj.renderOrder = 10;
  return obj;
}

function spheres(points, colors, sizes, radius, xray) {
  const n = points.length / 3;
  const geo = new THREE.SphereGeometry(1, 14, 10);
  const mat = new THREE.MeshPhongMaterial({ shininess: 40, depthTest: !xray });
  const obj = new THREE.InstancedMesh(geo, mat, Math.max(n, 1));
  obj.count = n;
  const m = new THREE.Matrix4();
  const c = new THREE.Color();
  for (let i = 0; i < n; i++) {
    const r = radius * (sizes ? sizes[i] : 1);
    m.makeScale(r, r, r).setPosition(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
    obj.setMatrixAt(i, m);
    c.setRGB(colors[3 * i], colors[3 * i + 1], colors[3 * i + 2]);  // already linear
    obj.setColorAt(i, c);
  }
  obj.frustumCulled = false;
  if (xray) obj.renderOrder = 11;
  return obj;
}

// ---------------------------------------------------------------------------------------------
// the viewer

export async function start(data) {
  const canvasHost = document.getElementById('pdt-canvas');
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(0xf4f5f7, 1);
  canvasHost.appendChild(renderer.domElement);

  const scene = new THREE.Scene();
  const root = new THREE.Group();  // the data, rotated so that its up axis is three's +y
  if (data.up === 'z') root.rotation.x = -Math.PI / 2;
  scene.add(root);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x667080, 1.6));
  const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
  const headlight = new THREE.DirectionalLight(0xffffff, 1.6);
  headlight.position.set(0.3, 0.6, 1);
  camera.add(headlight);
  scene.add(camera);

  const diag = data.diag;
  const layers = [];  // {name, kind, group (THREE.Group), offset, visible, ...}
  let sideBySide = !!data.sideBySide;
  let traj = null;  // the trajectory entry
  let frame = 0, showX0 = false;

  for (const L of data.layers) {
    const group = new THREE.Group();
    group.name = L.name;
    const entry = { name: L.name, kind: L.kind, group, offset: L.offset, visible: L.visible, data: L };
    if (L.kind === 'mesh') {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(arr(L.vertices), 3));
      g.setIndex(new THREE.BufferAttribute(arr(L.faces), 1));
      g.computeVertexNormals();
      g.computeBoundingSphere();
      const shaded = new THREE.Mesh(g, new THREE.MeshPhongMaterial({
        color: srgb(L.color), flatShading: true, side: THREE.DoubleSide, shininess: 15,
        polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
      }));
      shaded.visible = L.shaded;
      group.add(shaded);
      entry.shaded = shaded;
      entry.wire = null;  // built when first shown (large meshes have many edges)
      entry.setWire = (v) => {
        if (v && !entry.wire) {
          entry.wire = new THREE.LineSegments(new THREE.WireframeGeometry(g),
            new THREE.LineBasicMaterial({ color: 0x303540, transparent: true, opacity: 0.55 }));
          group.add(entry.wire);
        }
        if (entry.wire) entry.wire.visible = !!v;
      };
      entry.setWire(L.wireframe);
    } else if (L.kind === 'points') {
      const p = arr(L.points);
      const n = p.length / 3;
      const colors = L.colors ? rgbColors(arr(L.colors)) : uniformColors(n, L.color);
      const sizes = arr(L.sizes);
      const spheresOk = L.style === 'spheres' && n <= 20000;
      group.add(spheresOk ? spheres(p, colors, sizes, 0.006 * diag * L.size, L.xray)
                          : dots(p, colors, sizes, 0.004 * diag * L.size, L.xray));
    } else if (L.kind === 'segments') {
      const p = arr(L.points);
      const s = arr(L.segments);
      const pos = new Float32Array(s.length * 3);
      for (let i = 0; i < s.length; i++) {
        pos[3 * i] = p[3 * s[i]]; pos[3 * i + 1] = p[3 * s[i] + 1]; pos[3 * i + 2] = p[3 * s[i] + 2];
      }
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      let mat;
      if (L.colors) {
        const sc = rgbColors(arr(L.colors));
        const vc = new Float32Array(s.length * 3);
        for (let i = 0; i < s.length; i++) vc.set(sc.subarray(3 * (i >> 1), 3 * (i >> 1) + 3), 3 * i);
        g.setAttribute('color', new THREE.BufferAttribute(vc, 3));
        mat = new THREE.LineBasicMaterial({ vertexColors: true, depthTest: !L.xray });
      } else {
        mat = new THREE.LineBasicMaterial({ color: srgb(L.color), depthTest: !L.xray });
      }
      const lines = new THREE.LineSegments(g, mat);
      lines.frustumCulled = false;
      if (L.xray) lines.renderOrder = 9;
      group.add(lines);
    } else if (L.kind === 'trajectory') {
      const n = L.n, frames = L.frames;
      const x = arr(L.x), x0 = arr(L.x0);
      const colors = L.colors ? rgbColors(arr(L.colors)) : uniformColors(n, L.color);
      const live = new Float32Array(n * 3);
      live.set(x.subarray((frames - 1) * n * 3, frames * n * 3));
      const obj = dots(live, colors, null, 0.004 * diag * L.size, false);
      obj.geometry.attributes.position.setUsage(THREE.DynamicDrawUsage);
      group.add(obj);
      traj = { entry, obj, x, x0, n, frames, t: L.t };
      frame = frames - 1;
    } else {
      throw new Error('unknown layer kind ' + L.kind);
    }
    group.visible = L.visible;
    root.add(group);
    layers.push(entry);
  }

  function applyOffsets() {
    for (const e of layers) e.group.position.set(...(sideBySide ? e.offset : [0, 0, 0]));
  }
  applyOffsets();

  // --- camera ------------------------------------------------------------------------------
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = false;
  controls.screenSpacePanning = true;

  function fit() {
    const lo = sideBySide ? data.bounds.side[0] : data.bounds.overlay[0];
    const hi = sideBySide ? data.bounds.side[1] : data.bounds.overlay[1];
    const box = new THREE.Box3(new THREE.Vector3(...lo), new THREE.Vector3(...hi));
    root.updateMatrixWorld(true);
    box.applyMatrix4(root.matrixWorld);
    const center = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1e-6);
    const dist = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2) * 1.15;
    const dir = new THREE.Vector3(0.55, 0.45, 1.0).normalize();
    camera.position.copy(center).addScaledVector(dir, dist);
    camera.near = dist / 100; camera.far = dist * 100;
    camera.updateProjectionMatrix();
    controls.target.copy(center);
    controls.update();
  }

  function resize() {
    const w = canvasHost.clientWidth || window.innerWidth, h = canvasHost.clientHeight || window.innerHeight;
    renderer.setSize(w, h, true);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    const scale = h * renderer.getPixelRatio() / (2 * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2));
    root.traverse(o => { if (o.material && o.material.uniforms && o.material.uniforms.scale) o.material.uniforms.scale.value = scale; });
  }

  let pending = false;
  function render() {
    pending = false;
    renderer.render(scene, camera);
  }
  function requestRender() {
    if (!pending) { pending = true; requestAnimationFrame(render); }
  }
  controls.addEventListener('change', requestRender);
  window.addEventListener('resize', () => { resize(); requestRender(); });

  // --- the panel ---------------------------------------------------------------------------
  const panel = document.getElementById('pdt-layers');
  function checkbox(parent, label, checked, onchange, cls) {
    const row = document.createElement('label');
    row.className = cls || 'row';
    const box = document.createElement('input');
    box.type = 'checkbox'; box.checked = checked;
    box.addEventListener('change', () => { onchange(box.checked); requestRender(); });
    row.appendChild(box);
    row.appendChild(document.createTextNode(' ' + label));
    parent.appendChild(row);
    return box;
  }
  for (const e of layers) {
    const L = e.data;
    e.box = checkbox(panel, L.name, e.visible, v => setLayerVisible(e.name, v));
    e.box.dataset.layer = e.name;
    const sw = document.createElement('span');
    sw.className = 'swatch';
    const css = (L.swatch || [L.color]).map(c => `rgb(${c.map(v => Math.round(255 * v)).join(',')})`);
    sw.style.background = css.length > 1 ? `linear-gradient(90deg, ${css.join(', ')})` : css[0];
    e.box.parentNode.insertBefore(sw, e.box.nextSibling);
    const info = document.createElement('span');
    info.className = 'count';
    info.textContent = L.count;
    e.box.parentNode.appendChild(info);
    if (L.kind === 'mesh') {
      e.shadedBox = checkbox(panel, 'shaded', L.shaded, v => { e.shaded.visible = v; }, 'row sub');
      e.wireBox = checkbox(panel, 'wireframe', L.wireframe, v => e.setWire(v), 'row sub');
    }
  }
  const options = document.getElementById('pdt-options');
  if (data.hasOffsets) {
    checkbox(options, 'side by side', sideBySide, v => { sideBySide = v; applyOffsets(); fit(); });
  }
  const resetBtn = document.getElementById('pdt-reset');
  resetBtn.addEventListener('click', () => { fit(); requestRender(); });

  function setLayerVisible(name, v) {
    const e = layers.find(l => l.name === name);
    if (!e) throw new Error('no layer ' + name);
    e.visible = !!v; e.group.visible = !!v;
    if (e.box) e.box.checked = !!v;
  }

  // --- the trajectory ----------------------------------------------------------------------
  const bar = document.getElementById('pdt-timebar');
  const slider = document.getElementById('pdt-slider');
  const label = document.getElementById('pdt-time');
  const play = document.getElementById('pdt-play');
  let timer = null;
  function setFrame(i) {
    if (!traj) throw new Error('no trajectory in this view');
    frame = Math.max(0, Math.min(traj.frames - 1, Math.round(i)));
    const src = showX0 && traj.x0 ? traj.x0 : traj.x;
    const attr = traj.obj.geometry.attributes.position;
    attr.array.set(src.subarray(frame * traj.n * 3, (frame + 1) * traj.n * 3));
    attr.needsUpdate = true;
    slider.value = String(frame);
    label.textContent = `record ${frame + 1}/${traj.frames}  t = ${traj.t[frame]}` + (showX0 ? '  (x0 estimate)' : '  (x_t)');
  }
  function stop() { if (timer) { clearInterval(timer); timer = null; } play.textContent = '\u25b6 play'; }
  if (traj) {
    bar.style.display = '';
    slider.min = '0'; slider.max = String(traj.frames - 1); slider.step = '1';
    slider.addEventListener('input', () => { stop(); setFrame(Number(slider.value)); requestRender(); });
    play.addEventListener('click', () => {
      if (timer) { stop(); return; }
      if (frame >= traj.frames - 1) setFrame(0);
      play.textContent = '\u275a\u275a pause';
      timer = setInterval(() => {
        if (frame >= traj.frames - 1) { stop(); return; }
        setFrame(frame + 1); requestRender();
      }, 1000 / Math.max(1, data.fps));
    });
    if (traj.x0) {
      checkbox(options, 'show x0 estimate', false, v => { showX0 = v; setFrame(frame); });
    }
    setFrame(frame);
  } else {
    bar.style.display = 'none';
  }

  document.getElementById('pdt-title').textContent = data.title;
  resize();
  fit();
  render();

  window.pdtViewer = {
    ready: true,
    layers: () => layers.map(e => ({ name: e.name, kind: e.kind, visible: e.visible })),
    setLayerVisible: (name, v) => { setLayerVisible(name, v); render(); },
    setMeshStyle: (name, shaded, wireframe) => {
      const e = layers.find(l => l.name === name && l.kind === 'mesh');
      if (!e) throw new Error('no mesh layer ' + name);
      e.shaded.visible = !!shaded; e.setWire(!!wireframe);
      e.shadedBox.checked = !!shaded; e.wireBox.checked = !!wireframe;
      render();
    },
    frames: traj ? traj.frames : 0,
    frame: () => frame,
    setFrame: (i) => { stop(); setFrame(i); render(); },
    setShowX0: (v) => { showX0 = !!v; if (traj) setFrame(frame); render(); },
    setSideBySide: (v) => { sideBySide = !!v; applyOffsets(); fit(); render(); },
    resetView: () => { fit(); render(); },
    render,
  };
}
