// Node tests of hostile and extreme input through the WASM build (pkg/node): files that used to trap or run
// away, and API arguments that used to wrap or pass silently. The native side of each case is in
// wasm/tests/hostile_input.rs. The Studio cases need a model: models/ or COMET_MODEL_DIR.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { existsSync, readFileSync, readdirSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));
const modelDir = process.env.COMET_MODEL_DIR || join(root, 'models');
const haveModel = existsSync(join(modelDir, 'comet.onnx')) && existsSync(join(modelDir, 'comet.json'));
const SKIP = 'no model: comet.onnx and comet.json are not in models/ (set COMET_MODEL_DIR)';
const corpus = join(root, 'wasm', 'tests', 'corpus');

function studio() {
  const keyframes = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes;
  const standing = keyframes.find((k) => k.name === 'standing');
  const s = new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    undefined, new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
  return { s, standing };
}

test('the crash corpus imports or fails with a clean message, never a trap', () => {
  for (const name of readdirSync(corpus).filter((n) => n.endsWith('.bvh'))) {
    try {
      const clip = core.MotionClip.fromBvh(readFileSync(join(corpus, name)));
      assert.ok(clip.positions().every(Number.isFinite), `${name}: non-finite positions`);
      clip.free();
    } catch (e) {
      assert.ok(!/unreachable|RuntimeError/.test(String(e)), `${name}: ${e}`);
      assert.ok(!/[\u0000-\u001f\u007f]/.test(e.message), `${name}: control characters in ${JSON.stringify(e.message)}`);
    }
  }
  assert.throws(() => core.MotionClip.fromBvh(readFileSync(join(corpus, 'frame-time-1e5.bvh'))), /frame time .*input budget/);
  assert.throws(() => core.MotionClip.fromBvh(readFileSync(join(corpus, 'frames-claimed-4e6.bvh'))), /input budget/);
});

test('seeds must be integers in 0..2^64; a BigInt no longer wraps', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s, standing } = studio();
  const pose = new Float32Array(standing.pose);
  const root = new Float32Array(standing.root);
  for (const bad of [-1n, 2n ** 64n, 1.5, -3, NaN, 'seven', undefined]) {
    assert.throws(() => s.restart(pose, root, bad), /restart: the seed must be an integer/, String(bad));
  }
  s.restart(pose, root, 2n ** 64n - 1n);
  s.restart(pose, root, 42);
});

test('keyframes with non-finite or far-out values are refused, naming the argument', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s, standing } = studio();
  const far = new Float32Array(standing.pose);
  far[140] = 1e30;
  assert.throws(() => s.restart(far, new Float32Array(standing.root), 1n), /restart: pose\[140\]/);
  assert.throws(() => s.setInbetween(far, new Float32Array(standing.root), 30), /setInbetween: pose\[140\]/);
  assert.throws(() => s.setInbetween(new Float32Array(standing.pose), new Float32Array([1e30, 0, 0]), 30), /root x/);
  assert.throws(() => s.setGoal(0, 1e30, 0, 0.9, -1), /beyond/);
});

test('blocking calls are capped: a negative count is an error, not four billion frames', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s } = studio();
  assert.throws(() => s.step(-1), /step: frames = 4294967295 is more than 600/);
  assert.throws(() => s.rgfCostMs(-1), /rgfCostMs: reps = 4294967295/);
  assert.equal(s.step(2), 2);
});
