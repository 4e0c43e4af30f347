// A call on a freed core handle names the object and the call (web/src/freed-handle.js, which the page wraps
// every handle in), instead of wasm-bindgen's "null pointer passed to rust".
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { guarded } from '../../web/src/freed-handle.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));

const modelDir = process.env.COMET_MODEL_DIR || join(root, 'models');
const haveModel = existsSync(join(modelDir, 'comet.onnx')) && existsSync(join(modelDir, 'comet.json'));

function studio() {
  const standing = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes.find((k) => k.name === 'standing');
  return new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    undefined, new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
}

test('a freed handle says which object was used after free(), and works while alive', (t) => {
  if (!haveModel) return t.skip('no model: comet.onnx and comet.json are not in models/ (set COMET_MODEL_DIR)');
  const s = guarded(studio(), 'Studio');
  assert.ok(s instanceof core.Studio, 'the proxy can still be passed back to the core');
  s.step(3);
  const clip = s.recentClip(10);
  assert.equal(clip.frameCount, 4);
  const part = clip.slice(0, 2);
  assert.equal(part.frameCount, 2);
  part.free();
  assert.throws(() => part.frameCount, /MotionClip\.frameCount: this object was used after free\(\)/);
  // Other errors pass through unchanged.
  assert.throws(() => clip.slice(2, 2), (e) => !/after free/.test(e.message));
  s.free();
  assert.throws(() => s.step(1), /Studio\.step\(\): this object was used after free\(\)/);
});
