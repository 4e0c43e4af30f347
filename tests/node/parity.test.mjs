// Parity of the WASM decoder with the trainer's goldens and with onnxruntime-node running the same ONNX file in
// this process: max abs difference of the standardised δ below 1e-4, for both builds of the core (simd128, and
// relaxed SIMD's fused multiply-add where this Node runs it).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { setFlagsFromString } from 'node:v8';
import { hasRelaxedSimd } from '../../web/src/relaxed-simd.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));
// Node 20's V8 has relaxed SIMD behind this flag (later versions have it on, and ignore the flag).
if (!hasRelaxedSimd()) setFlagsFromString('--experimental-wasm-relaxed-simd');
const relaxedDir = join(root, 'pkg', 'node-relaxed');
const relaxedSkip = !existsSync(join(relaxedDir, 'comet_bg.wasm')) ? 'the relaxed-SIMD build is missing (scripts/build-wasm.sh node)'
  : !hasRelaxedSimd() ? 'this Node has no relaxed SIMD' : false;
const modelDir = process.env.COMET_MODEL_DIR ?? join(root, 'models');
const goldenPath = [join(modelDir, 'goldens', 'decoder.json'), join(modelDir, 'decoder.json')].find(existsSync);
const haveModel = existsSync(join(modelDir, 'comet.onnx')) && goldenPath;

for (const build of [{ name: 'simd128', load: () => core }, { name: 'relaxed-SIMD', load: () => require(join(relaxedDir, 'comet.js')), skip: relaxedSkip }]) {
  test(`the WASM decoder (${build.name}) matches the goldens and onnxruntime-node`, { skip: (!haveModel && 'no trained model with goldens') || build.skip }, async () => {
    const onnx = readFileSync(join(modelDir, 'comet.onnx'));
    const meta = readFileSync(join(modelDir, 'comet.json'), 'utf8');
    const golden = JSON.parse(readFileSync(goldenPath, 'utf8'));
    const decoder = new (build.load().DecoderStep)(onnx, meta);
    const ort = require('onnxruntime-node');
    const session = await ort.InferenceSession.create(onnx, { intraOpNumThreads: 1 });
    let worstGolden = 0;
    let worstOrt = 0;
    for (const step of golden.steps) {
      const pose = new Float32Array(step.pose);
      const intention = new Float32Array(step.intention.flat());
      const mask = new Float32Array(step.mask);
      const z = new Float32Array(step.z);
      const ours = decoder.run(pose, intention, mask, z);
      const theirs = (await session.run({
        pose: new ort.Tensor('float32', pose, [1, 265]),
        intention: new ort.Tensor('float32', intention, [1, 7, 3]),
        mask: new ort.Tensor('float32', mask, [1, 7]),
        z: new ort.Tensor('float32', z, [1, 64]),
      })).delta.data;
      for (let i = 0; i < ours.length; i++) {
        worstGolden = Math.max(worstGolden, Math.abs(ours[i] - step.delta[i]));
        worstOrt = Math.max(worstOrt, Math.abs(ours[i] - theirs[i]));
      }
    }
    assert.ok(worstGolden < 1e-4, `WASM vs goldens: ${worstGolden}`);
    assert.ok(worstOrt < 1e-4, `WASM vs onnxruntime-node: ${worstOrt}`);
  });
}

test('a broken model file is refused with an error, not a crash', () => {
  assert.throws(() => new core.DecoderStep(new Uint8Array([1, 2, 3, 4]), '{}'), Error);
  assert.throws(() => new core.DecoderStep(new Uint8Array(), 'not json'), Error);
});
