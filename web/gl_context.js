// The canvas's WebGL 2 context as the viewer draws with it (scene.js). Its own module, without
// three.js, so the render worker starts the context while three.js is still loading (a context's
// start takes tens to hundreds of ms on a software GL).

// A software rasteriser's renderer string (WEBGL_debug_renderer_info).
const kSoftware = /SwiftShader|llvmpipe|softpipe|Software/i;

// MSAA by the page's aa= parameter: '1' on, '0' off, absent: on unless WebGL is a software
// rasteriser (SwiftShader, llvmpipe), where 4x MSAA halves the frame rate (docs/benchmarks.md
// §12). Finding out costs a 1x1 context (made and lost here): the canvas's own context cannot
// be asked before its attributes are fixed.
export function wantMsaa(aaParam) {
  if (aaParam === '1') return true;
  if (aaParam === '0') return false;
  const canvas = typeof OffscreenCanvas !== 'undefined' ? new OffscreenCanvas(1, 1)
                                                        : document.createElement('canvas');
  const gl = canvas.getContext('webgl2');
  if (!gl) return true;
  const dbg = gl.getExtension('WEBGL_debug_renderer_info');
  const name = gl.getParameter(dbg ? dbg.UNMASKED_RENDERER_WEBGL : gl.RENDERER);
  gl.getExtension('WEBGL_lose_context')?.loseContext();
  return !kSoftware.test(name);
}

// No preserveDrawingBuffer: it costs a copy of the drawing buffer every frame, and screenshots
// read the composited page, not the buffer. No stencil: nothing here uses one.
export function createContext(canvas, aa) {
  return canvas.getContext('webgl2', { alpha: true, depth: true, stencil: false, antialias: aa,
                                       premultipliedAlpha: true, preserveDrawingBuffer: false });
}
