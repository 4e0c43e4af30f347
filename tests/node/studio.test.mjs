// Node tests of the app-facing Studio API on the WASM build (pkg/node): click goals, markers, intention
// arrows, steering, waypoints, export. They need a model: models/ or COMET_MODEL_DIR.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));
const modelDir = process.env.COMET_MODEL_DIR || join(root, 'models');
const haveModel = existsSync(join(modelDir, 'comet.onnx')) && existsSync(join(modelDir, 'comet.json'));
const SKIP = 'no model: comet.onnx and comet.json are not in models/ (set COMET_MODEL_DIR)';

function studio() {
  const keyframes = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes;
  const standing = keyframes.find((k) => k.name === 'standing');
  const s = new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    undefined, new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
  return { s, standing, keyframes };
}

const markers = (m) => Array.from({ length: m.length / 5 }, (_, i) => Array.from(m.subarray(i * 5, i * 5 + 5)));

test('a floor click sets goals for the ticked joints, each at its height and on its side', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s } = studio();
  const p = s.positions().slice();
  const goal = [p[0] + 3, p[1]];
  s.setClickGoals(goal[0], goal[1], new Uint8Array([1, 0, 0, 0, 1, 1]), new Float32Array([0.9, 0, 0, 0, 1.1, 1.3]));
  const m = markers(s.goalMarkers());
  assert.deepEqual(m.map((x) => x[0]), [0, 4, 5]);
  assert.ok(m.every((x) => x[4] === 1));
  assert.ok(Math.abs(m[0][1] - goal[0]) < 1e-5 && Math.abs(m[0][2] - goal[1]) < 1e-5 && Math.abs(m[0][3] - 0.9) < 1e-6);
  // Walking along +X, the character's left is +Y.
  assert.ok(m[1][2] > goal[1] + 0.1 && m[2][2] < goal[1] - 0.1, `wrists at y ${m[1][2]}, ${m[2][2]}`);
  assert.ok(Math.abs(m[1][3] - 1.1) < 1e-6 && Math.abs(m[2][3] - 1.3) < 1e-6);
  assert.throws(() => s.setClickGoals(0, 0, new Uint8Array([1]), new Float32Array([1])), /6/);
  assert.throws(() => s.setClickGoals(NaN, 0, new Uint8Array(6).fill(1), new Float32Array(6)), /non-finite/);
});

test('intention arrows start at the controlled joint and stay shorter than a metre', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s } = studio();
  const p = s.positions().slice();
  s.setClickGoals(p[0] + 4, p[1] + 1, new Uint8Array([1, 0, 0, 0, 0, 0]), new Float32Array([p[2], 0, 0, 0, 0, 0]));
  s.step(1);
  const a = s.intentionArrows();
  assert.equal(a.length, 14, 'the pelvis token and the orientation token');
  assert.deepEqual([a[0], a[7]], [0, 6]);
  const q = s.positions().slice();
  for (let k = 0; k < 3; k++) assert.ok(Math.abs(a[1 + k] - q[k]) < 1e-4);
  const len = Math.hypot(a[4] - a[1], a[5] - a[2], a[6] - a[3]);
  assert.ok(len > 0.5 && len < 1, `pelvis arrow ${len} m (1 − e^−d for d ≈ 4 m)`);
  const facing = Math.hypot(a[11] - a[8], a[12] - a[9]);
  assert.ok(Math.abs(facing - 1) < 1e-4, `the facing arrow is a unit vector, got ${facing}`);
});

test('steering puts a pelvis goal ahead; waypoints mark the current one active', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s } = studio();
  const p = s.positions().slice();
  s.steer(0, 2, 1.5);
  let m = markers(s.goalMarkers());
  assert.equal(m.length, 1);
  assert.ok(Math.abs(m[0][1] - p[0]) < 1e-5 && Math.abs(m[0][2] - (p[1] + 1.5)) < 1e-5);
  s.steer(0, 0, 0);
  assert.equal(s.goalMarkers().length, 0);
  s.queueWaypoint(p[0] + 2, p[1], 0.2);
  s.queueWaypoint(p[0] + 2, p[1] + 2, 0.2);
  m = markers(s.goalMarkers());
  assert.deepEqual(m.map((x) => x[4]), [1, 0]);
});

test('in-betweening ahead, recording, trimming and GLB export', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s, keyframes } = studio();
  s.setInbetweenAhead(new Float32Array(keyframes.find((k) => k.name === 'both hands up').pose), 1.0, 30);
  assert.equal(markers(s.goalMarkers()).length, 0, 'in-betweening is not drawn as click goals');
  s.step(20);
  assert.equal(s.historyLength, 21);
  const clip = s.recentClip(1000);
  assert.equal(clip.frameCount, 21);
  const part = clip.slice(5, 15);
  assert.equal(part.frameCount, 10);
  assert.throws(() => clip.slice(10, 10), /empty/);
  const glb = Buffer.from(part.toGlb());
  assert.equal(glb.toString('latin1', 0, 4), 'glTF');
  assert.equal(glb.readUInt32LE(8), glb.length);
  const again = core.MotionClip.fromBvh(new TextEncoder().encode(part.toBvh()));
  assert.equal(again.frameCount, 10);
  assert.equal(JSON.parse(again.info()).rig, 'canonical');
});

test('a broken default reference is refused and changes nothing', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const { s } = studio();
  assert.equal(s.hasDefaultReference, false);
  assert.equal(s.rgfCostMs(3), 0);
  assert.throws(() => s.setDefaultReference('{"not": "a mixture"}'));
  assert.equal(s.hasDefaultReference, false);
  assert.equal(s.referenceComponents, 0);
});
