// The viewer's drawing: three.js scene, the native decoder's shading and orbit camera, on a
// canvas given to it. Runs in the decoder worker on an OffscreenCanvas (the page transferred
// its canvas: the decoded mesh and frames never leave the worker), or on the page's thread
// with the page's own canvas where OffscreenCanvas is missing (docs/web.md). No DOM here.
//
// three.js by its path, not the import map's name: a worker's imports do not see the page's
// import map.
import * as THREE from './three/three.module.min.js';

import { createContext } from './gl_context.js';

// The native decoder's shading (decoder/src/render/gl.cpp kMeshFs): headlight + cool fill +
// rim, in view space, linear colours with gamma 2.2 at the end; so a screenshot compares with
// `decoder --dump` PNGs. One skin colour (the native one also paints eyes, teeth and lips).
const lin = (c) => Math.pow(c / 255, 2.2);
function makeMaterial() {
  return new THREE.ShaderMaterial({
    glslVersion: THREE.GLSL3,
    side: THREE.DoubleSide,
    uniforms: { u_col: { value: new THREE.Vector3(lin(226), lin(170), lin(140)) } },
    vertexShader: `
      out vec3 v_pos;
      out vec3 v_nrm;
      void main() {
        vec4 p = modelViewMatrix * vec4(position, 1.0);
        v_pos = p.xyz;
        v_nrm = normalMatrix * normal;
        gl_Position = projectionMatrix * p;
      }`,
    fragmentShader: `
      uniform vec3 u_col;
      in vec3 v_pos;
      in vec3 v_nrm;
      out vec4 frag;
      void main() {
        vec3 n = normalize(v_nrm);
        if (!gl_FrontFacing) n = -n;
        vec3 v = normalize(-v_pos);
        vec3 l_head = normalize(v + vec3(0.0, 0.35, 0.0));
        vec3 l_fill = normalize(vec3(-0.8, 0.3, 0.5));
        vec3 l_rim = normalize(vec3(0.7, 0.4, -0.6));
        float d_head = max(dot(n, l_head), 0.0);
        float d_fill = max(dot(n, l_fill), 0.0);
        float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * max(dot(n, l_rim) + 0.5, 0.0);
        float spec = pow(max(dot(n, normalize(l_head + v)), 0.0), 48.0);
        vec3 c = u_col * (0.10 + 0.85 * d_head + vec3(0.22, 0.25, 0.32) * d_fill)
               + vec3(0.10) * spec + vec3(0.25, 0.27, 0.32) * rim;
        frag = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
      }`,
  });
}

// The orbit camera of the native viewer (decoder/src/render/camera.cpp, window.cpp): yaw and
// pitch about the fitted box's centre, wheel zoom, reset to the fitted front view.
export class FaceScene {
  // canvas: HTMLCanvasElement or OffscreenCanvas; width, height in CSS pixels; dpr; aa: MSAA;
  // context: the canvas's WebGL 2 context if made already (gl_context.js).
  constructor(canvas, { width, height, dpr = 1, aa = true, context = null }) {
    this.renderer = new THREE.WebGLRenderer({ canvas, context: context ?? createContext(canvas, aa),
                                              antialias: aa, alpha: true });
    this.renderer.setClearColor(0x000000, 0);
    // The shader writes gamma-encoded colour itself; linear output also gives the warm-up's
    // render target and the canvas one program (three keys programs by output colour space).
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.aa = aa;
    const gl = this.renderer.getContext();
    const dbg = gl.getExtension('WEBGL_debug_renderer_info');
    this.rendererName = dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL)
                            : gl.getParameter(gl.RENDERER);
    this.scene = new THREE.Scene();
    // fov_y 0.6 rad, as the native OrbitCamera (decoder/include/fapstream/decoder/render.hpp).
    this.camera = new THREE.PerspectiveCamera(THREE.MathUtils.radToDeg(0.6), 1, 0.01, 100);
    this.material = makeMaterial();
    this.mesh = null;
    this.orbit = { target: new THREE.Vector3(), radius: 1, distance: 3, home: 3, yaw: 0, pitch: 0 };
    this.size = { width: 0, height: 0, dpr: 0 };
    this.resize(width, height, dpr);
  }

  resize(width, height, dpr) {
    const s = this.size;
    if (s.width === width && s.height === height && s.dpr === dpr) return;
    Object.assign(s, { width, height, dpr });
    this.renderer.setPixelRatio(dpr);
    this.renderer.setSize(width, height, false);  // false: an OffscreenCanvas has no style
    this.camera.aspect = width / Math.max(height, 1);
    this.placeCamera();
  }

  // Compiles the program and draws one indexed triangle of a few pixels into a render target of
  // the canvas's size and sample count, as the face's draw will be: a software GL (SwiftShader)
  // compiles its vertex and pixel routines at the first draw that covers pixels, hundreds of ms;
  // done (gl.finish) before the preamble is decoded, that work is out of the way. Not on the
  // canvas: a drawn canvas is read back at every commit of the page under software compositing,
  // and that readback would wait on the GPU process on this thread just when the mesh arrives.
  async warmUp() {
    const warm = new THREE.Mesh(new THREE.BufferGeometry(), this.material);
    const d = 0.005;  // ~4 px at 480 px high, 1 unit in front of the camera
    warm.geometry.setAttribute('position', new THREE.BufferAttribute(
        new Float32Array([-d, -d, -1, d, -d, -1, 0, d, -1]), 3));
    warm.geometry.setAttribute('normal', new THREE.BufferAttribute(
        new Float32Array([0, 0, 1, 0, 0, 1, 0, 0, 1]), 3));
    warm.geometry.setIndex(new THREE.BufferAttribute(new Uint32Array([0, 1, 2]), 1));
    const scene = new THREE.Scene();
    scene.add(warm);
    const camera = new THREE.PerspectiveCamera(34, 1, 0.1, 10);
    const size = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    const target = new THREE.WebGLRenderTarget(size.x, size.y, { samples: this.aa ? 4 : 0 });
    this.renderer.setRenderTarget(target);
    await this.renderer.compileAsync(scene, camera);
    this.hooks?.mark('compiled');
    this.renderer.render(scene, camera);
    this.renderer.setRenderTarget(null);
    this.renderer.getContext().finish();
    target.dispose();
    warm.geometry.dispose();
  }

  // The neutral mesh: index Uint32Array, positions and normals Float32Array (kept: the
  // geometry's arrays, overwritten by each frame).
  setModel({ index, positions, normals }) {
    if (this.mesh) {
      this.scene.remove(this.mesh);
      this.mesh.geometry.dispose();
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(positions, 3).setUsage(THREE.DynamicDrawUsage));
    g.setAttribute('normal', new THREE.BufferAttribute(normals, 3).setUsage(THREE.DynamicDrawUsage));
    g.setIndex(new THREE.BufferAttribute(index, 1));
    this.mesh = new THREE.Mesh(g, this.material);
    this.mesh.frustumCulled = false;
    this.mesh.matrixAutoUpdate = false;  // never moves: no matrix recomputed per frame
    this.scene.add(this.mesh);
    this.fit(positions);
  }

  // A deformed frame (3 floats per vertex each) into the geometry; uploaded at the next draw.
  setFrame(positions, normals) {
    const g = this.mesh?.geometry;
    if (!g || positions.length !== g.attributes.position.array.length) return;
    g.attributes.position.array.set(positions);
    g.attributes.normal.array.set(normals);
    g.attributes.position.needsUpdate = true;
    g.attributes.normal.needsUpdate = true;
  }

  // OrbitCamera::fit: front view of the neutral bounding box with a 12% margin, from its front
  // face.
  fit(pos) {
    const box = new THREE.Box3().setFromArray(pos);
    const o = this.orbit;
    box.getCenter(o.target);
    const half = box.getSize(new THREE.Vector3()).multiplyScalar(0.5);
    o.radius = Math.max(half.length(), 1e-6);
    const t = Math.tan(0.3);
    const need = Math.max(half.y / t, half.x / (t * Math.max(this.camera.aspect, 1e-3)));
    o.distance = o.home = 1.12 * need + half.z;
    o.yaw = o.pitch = 0;
    this.placeCamera();
  }

  // Input from the page (window.cpp's rules): drag by dx, dy pixels; wheel steps; reset.
  rotate(dx, dy) {
    this.orbit.yaw -= dx * 0.008;
    this.orbit.pitch = Math.min(1.5, Math.max(-1.5, this.orbit.pitch + dy * 0.008));
    this.placeCamera();
  }
  zoom(steps) {
    const o = this.orbit;
    o.distance = Math.min(o.home * 6, Math.max(o.radius * 0.3, o.distance * Math.pow(0.9, steps)));
    this.placeCamera();
  }
  home() {
    Object.assign(this.orbit, { distance: this.orbit.home, yaw: 0, pitch: 0 });
    this.placeCamera();
  }

  placeCamera() {
    const o = this.orbit, c = this.camera, cp = Math.cos(o.pitch);
    c.position.set(o.target.x + o.distance * Math.sin(o.yaw) * cp,
                   o.target.y + o.distance * Math.sin(o.pitch),
                   o.target.z + o.distance * Math.cos(o.yaw) * cp);
    c.lookAt(o.target);
    c.near = Math.max(o.distance - 2 * o.radius, o.distance * 0.01);
    c.far = o.distance + 2 * o.radius;
    c.updateProjectionMatrix();
  }

  render() {
    if (this.mesh) this.renderer.render(this.scene, this.camera);
  }
}

// Draws what the decoder worker posts (its `model` and `frame` messages) at the display rate:
// in the render worker on an OffscreenCanvas, or on the page without one. hooks:
//   release(frame)   gives a frame's buffers back to the decoder's pool (transfer)
//   drawn(index, intervals, count, at)   frames drawn: the index on screen, the rAF intervals
//                    (ms) since the last call, their count, `at` = epoch ms of the last draw
//   mark(key)        a timing mark
export class Drawer {
  constructor(canvas, { width, height, dpr, aa, context = null }, hooks) {
    this.view = new FaceScene(canvas, { width, height, dpr, aa, context });
    this.hooks = hooks;
    this.view.hooks = hooks;
    hooks.mark('renderer');
    this.shown = null;      // the newest frame, not yet in the geometry
    this.index = -1;        // the frame on screen
    this.last = 0;          // the last draw's rAF time
    this.batch = { frames: 0, intervals: [], posted: -1, at: 0 };
    const raf = globalThis.requestAnimationFrame?.bind(globalThis);
    this.raf = raf ?? ((f) => setTimeout(() => f(performance.now()), 16));
  }

  // Compiles the program (FaceScene.warmUp), then draws every animation frame.
  async start() {
    await this.view.warmUp();
    this.hooks.mark('program');
    this.started = true;
    if (this.shown && this.index < 0) this.frame(performance.now());
    const loop = (now) => {
      this.raf(loop);
      this.frame(now);
    };
    this.raf(loop);
  }

  message(m) {
    if (m.type === 'model') {
      this.view.setModel(m);
      this.hooks.mark('mesh');
      this.index = -1;
      if (this.shown) this.hooks.release(this.shown);
      this.shown = null;
    } else if (m.type === 'frame') {
      if (this.shown) this.hooks.release(this.shown);  // never drawn: a newer one is here
      this.shown = m;
      // The mesh's first frame is drawn at once: the next animation frame may wait for the
      // GPU process to show the warm-up's (a software GL compiles its pixel routine then).
      if (this.index < 0 && this.started) this.frame(performance.now());
    }
  }

  frame(now) {
    const view = this.view;
    // Nothing to draw before the mesh's first decoded frame (the page's background shows): a
    // draw of the neutral mesh would only delay that frame's arrival on this thread.
    if (!view.mesh || (this.index < 0 && !this.shown)) return;
    if (this.shown) {
      if (this.index < 0) this.hooks.mark('draw_call');  // the mesh's first frame
      view.setFrame(this.shown.positions, this.shown.normals);
      this.index = this.shown.index;
      this.hooks.release(this.shown);
      this.shown = null;
    }
    view.render();
    const b = this.batch;
    b.frames++;
    if (this.last) b.intervals.push(now - this.last);
    this.last = now;
    // To the page at once when another frame is first shown, else 5 times a second.
    if (this.index !== b.posted || now - b.at >= 200) {
      this.hooks.drawn(this.index, b.intervals, b.frames, performance.timeOrigin + performance.now());
      this.batch = { frames: 0, intervals: [], posted: this.index, at: now };
    }
  }
}
