// Node tests of style capture on the WASM build (pkg/node): the page's worker API (`StyleFitter`) adapts the walk
// mixture to a clip and hands the mixture back as bytes that `Studio.useStyleMixture` installs; bad bytes are an
// error, not a crash. They need the walk mixture (models/rgf-walk-gmm.json) and a model for the Studio.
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
const walkPath = join(modelDir, 'rgf-walk-gmm.json');
const haveModel = ['comet.onnx', 'comet.json', 'rgf-walk-gmm.json'].every((f) => existsSync(join(modelDir, f)));
const SKIP = 'no model: comet.onnx, comet.json and rgf-walk-gmm.json are not in models/ (set COMET_MODEL_DIR)';

function studio() {
  const keyframes = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes;
  const standing = keyframes.find((k) => k.name === 'standing');
  return new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    readFileSync(walkPath, 'utf8'), new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
}

/** The Studio's own guided walk toward a goal 3 m ahead, exported as BVH and opened again (as an animator's
 * file comes in: the import re-derives the rotations from the bones, as for the training data), `frames`
 * frames. */
function walkedClip(s, frames) {
  const p = s.positions();
  s.setGoal(0, p[0] + 3, p[1], 0.9, -1);
  s.step(frames);
  const recorded = s.recentClip(frames);
  const clip = core.MotionClip.fromBvh(new TextEncoder().encode(recorded.toBvh()));
  recorded.free();
  return clip;
}

test('a walk clip adapts the walk mixture by gait phase, and the page installs the result', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  const clip = walkedClip(s, 240);
  const fitter = new core.StyleFitter(readFileSync(walkPath, 'utf8'));
  const bytes = fitter.fit(clip, 0, clip.frameCount, 50, 1n);
  const report = JSON.parse(fitter.lastReport);
  assert.equal(report.method_used, 'adapt', report.explainer);
  assert.ok(report.components_kept >= 1 && report.components_kept <= 50, `${report.components_kept} kept`);
  assert.ok(report.effective_components >= 1 && report.effective_components <= report.components_kept + 1e-9);
  assert.ok(Number.isFinite(report.log_likelihood));
  assert.match(report.explainer, /components kept/);
  // The mixture's binary file carries its selection (version 2) and installs as the feedback's reference.
  assert.equal(String.fromCharCode(...bytes.subarray(0, 4)), 'CGMM');
  assert.equal(new DataView(bytes.buffer, bytes.byteOffset).getUint32(4, true), 2);
  s.useStyleMixture(bytes);
  s.step(30);
  assert.ok(Array.from(s.positions()).every(Number.isFinite));
  assert.equal(s.playbackRate, 1, 'without the clip\'s cadence the model steps once a frame');
  // The clip's cadence from the report plays the walk at it: a clip at half the model's own steps per second
  // slows the playback once the model has walked a few seconds toward a goal.
  assert.ok(report.steps_per_s > 0.5 && report.steps_per_s < 3.5, `${report.steps_per_s} steps/s`);
  assert.match(report.explainer, /steps\/s/);
  s.useStyleMixture(bytes, report.steps_per_s / 2);
  const p = s.positions();
  s.setGoal(0, p[0] + 4, p[1], 0.9, -1);
  s.step(150);
  assert.ok(s.playbackRate < 0.75, `playback rate ${s.playbackRate}`);
  assert.ok(Array.from(s.positions()).every(Number.isFinite));
  // A timed goal counts shown frames: a right-wrist goal due in 60 frames is pursued after 40 and has lapsed
  // after 80, although at this rate 80 shown frames are under 60 of the model's.
  const RIGHT_WRIST = 5, MASK = 7 * 3;
  const q = s.positions();
  s.setGoal(RIGHT_WRIST, q[0] + 0.4, q[1], 1.2, 60);
  s.step(40);
  assert.equal(s.diagnostics()[MASK + RIGHT_WRIST], 1, 'the wrist goal is pursued before its deadline');
  s.step(40);
  assert.equal(s.diagnostics()[MASK + RIGHT_WRIST], 0, `the wrist goal lapsed by its deadline (rate ${s.playbackRate})`);
  s.useStyleMixture(bytes, Number.NaN);
  assert.equal(s.playbackRate, 1, 'a cadence that is not a number is ignored');
  // The same clip fits the same way.
  assert.deepEqual(fitter.fit(clip, 0, clip.frameCount, 50, 1n), bytes);
  // Broken bytes are an error and the style in use stays.
  assert.throws(() => s.useStyleMixture(bytes.subarray(0, bytes.length - 4)), /selection|length/);
  assert.throws(() => s.useStyleMixture(new Uint8Array([1, 2, 3])), /truncated|CGMM/);
  assert.throws(() => fitter.fit(clip, 10, 10, 50, 1n), /empty/);
  s.step(1);
  clip.free();
  fitter.free();
  s.free();
});

test('with a style, a restart records the start as shown: the export does not jump at its first frame', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  const clip = walkedClip(s, 240);
  const fitter = new core.StyleFitter(readFileSync(walkPath, 'utf8'));
  s.useStyleMixture(fitter.fit(clip, 0, clip.frameCount, 50, 1n));
  const keyframes = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes;
  const standing = keyframes.find((k) => k.name === 'standing');
  s.restart(new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
  const start = Array.from(s.positions());
  s.step(30);
  const recorded = s.recentClip(s.historyLength);
  assert.equal(recorded.frameCount, 31);
  const first = Array.from(recorded.positions().subarray(0, start.length));
  const worst = Math.max(...first.map((x, i) => Math.abs(x - start[i])));
  assert.ok(worst < 1e-3, `the recording's first frame is the shown start pose (off by ${worst} m)`);
  // Opened again, no frame is taken for a calibration pose.
  const back = core.MotionClip.fromBvh(new TextEncoder().encode(recorded.toBvh()));
  assert.equal(back.frameCount, 31);
  recorded.free();
  back.free();
});
