// Whether this WebAssembly engine runs relaxed SIMD: it validates a minimal module whose one function is
// `f32x4.relaxed_madd` of three zero vectors. The core ships two builds of one module (scripts/build-wasm.sh):
// simd128 everywhere, and one whose dense kernels use relaxed SIMD's fused multiply-add, loaded where this says
// yes (Chromium-based browsers since 114, Node 22 and later, Node 20 behind --experimental-wasm-relaxed-simd).
// Plain JavaScript so that the app (TypeScript, bundled) and the Node bench and tests share it.

const zeroVector = [0xfd, 0x0c, ...new Array(16).fill(0)]; // v128.const 0
const body = [0x00, ...zeroVector, ...zeroVector, ...zeroVector, 0xfd, 0x85, 0x02, 0x0b]; // no locals; madd; end
const PROBE = new Uint8Array([
  0x00, 0x61, 0x73, 0x6d, 0x01, 0x00, 0x00, 0x00, // "\0asm", version 1
  0x01, 0x05, 0x01, 0x60, 0x00, 0x01, 0x7b, // type section: () -> v128
  0x03, 0x02, 0x01, 0x00, // function section: one function of type 0
  0x0a, body.length + 2, 0x01, body.length, ...body, // code section
]);

/** @returns {boolean} */
export function hasRelaxedSimd() {
  try {
    return typeof WebAssembly === 'object' && WebAssembly.validate(PROBE);
  } catch {
    return false;
  }
}
