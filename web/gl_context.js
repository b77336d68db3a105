// The canvas's WebGL 2 context as the viewer draws with it (scene.js). Its own module, without
// three.js, so the render worker starts the context while three.js is still loading (a context's
// start takes hundreds of ms on a software GL). No preserveDrawingBuffer: it costs a copy of
// the drawing buffer every frame, and screenshots read the composited page, not the buffer.
// No stencil: nothing here uses one.
export function createContext(canvas, aa) {
  return canvas.getContext('webgl2', { alpha: true, depth: true, stencil: false, antialias: aa,
                                       premultipliedAlpha: true, preserveDrawingBuffer: false });
}
