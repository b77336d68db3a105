// The viewer's drawing thread: a module worker that owns the page's canvas (an OffscreenCanvas,
// transferred by index.html) and draws the mesh and frames the decoder worker sends it over a
// MessageChannel (scene.js Drawer). Its own thread, so three.js loads, the GL context starts
// and the program compiles while the decoder worker decodes the preamble, and neither waits for
// the page's thread (docs/web.md).
//
// From the page: canvas { canvas, port, width, height, dpr, aa (the aa= parameter or null) }
// (first), then resize
// { width, height, dpr }, rotate { dx, dy }, zoom { steps }, home {}.
// From the decoder (port): model, frame (decode_worker.js); to it: release.
// To the page: mark { key, at }, renderer { name }, drawn { index, intervals, frames, at },
// error { message }.
import { createContext, wantMsaa } from './gl_context.js';

const mark = (key) => self.postMessage({ type: 'mark', key,
                                         at: performance.timeOrigin + performance.now() });
mark('render_worker');
// three.js (670 KB) is fetched and compiled while the GL context starts (the canvas message);
// asked for next to scene.js, not after it has been fetched and parsed.
import('./three/three.module.min.js').catch(() => {});  // scene.js reports a failure
const sceneModule = import('./scene.js');

let drawer = null;
const early = [];  // view input before the drawer

async function start(m) {
  const aa = wantMsaa(m.aa);
  mark('probe');
  const context = createContext(m.canvas, aa);
  if (!context) {
    self.postMessage({ type: 'error', message: 'no WebGL 2 in this browser' });
    return;
  }
  mark('gl');
  const { Drawer } = await sceneModule;
  mark('modules');  // three.js fetched, parsed and run (in this worker)
  const port = m.port;
  drawer = new Drawer(m.canvas, { width: m.width, height: m.height, dpr: m.dpr, aa, context }, {
    release: (f) => port.postMessage({ type: 'release', positions: f.positions,
                                       normals: f.normals },
                                     [f.positions.buffer, f.normals.buffer]),
    drawn: (index, intervals, frames, at) =>
      self.postMessage({ type: 'drawn', index, intervals, frames, at }),
    mark,
  });
  self.postMessage({ type: 'renderer', name: drawer.view.rendererName });
  port.onmessage = (ev) => drawer.message(ev.data);
  for (const x of early.splice(0)) input(x);
  await drawer.start();
}

function input(m) {
  if (!drawer) {
    early.push(m);
    return;
  }
  if (m.type === 'resize') drawer.view.resize(m.width, m.height, m.dpr);
  else if (m.type === 'rotate') drawer.view.rotate(m.dx, m.dy);
  else if (m.type === 'zoom') drawer.view.zoom(m.steps);
  else if (m.type === 'home') drawer.view.home();
}

self.onmessage = (e) => {
  if (e.data.type !== 'canvas') {
    input(e.data);
    return;
  }
  start(e.data).catch((err) => self.postMessage({ type: 'error',
                                                  message: `Could not start the renderer: ${err}` }));
};
