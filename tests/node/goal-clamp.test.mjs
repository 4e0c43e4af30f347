// A floor click or a waypoint far from the character is brought within maxGoalDistanceM() of the pelvis, along
// the same direction, and the call returns the point it used (the page says so in its status line).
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
const PELVIS_ONLY = new Uint8Array([1, 0, 0, 0, 0, 0]);

function studio() {
  const standing = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes.find((k) => k.name === 'standing');
  return new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    undefined, new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
}

test('the core says how far a goal may be', () => {
  assert.equal(core.maxGoalDistanceM(), 12);
});

test('a near click is used as it is; a far one is brought in to the limit in the same direction', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  try {
    const [px, py, pz] = s.positions().slice(0, 3);
    const heights = new Float32Array([pz, 0, 0, 0, 0, 0]);
    const near = s.setClickGoals(px + 3, py + 4, PELVIS_ONLY, heights);
    assert.ok(Math.abs(near[0] - (px + 3)) < 1e-5 && Math.abs(near[1] - (py + 4)) < 1e-5, `near click used as ${near}`);
    const far = s.setClickGoals(px + 87, py, PELVIS_ONLY, heights);
    assert.ok(Math.abs(Math.hypot(far[0] - px, far[1] - py) - core.maxGoalDistanceM()) < 1e-3, `far click used as ${far}`);
    assert.ok(far[0] > px && Math.abs(far[1] - py) < 1e-3, 'in the direction of the click');
    const waypoint = s.queueWaypoint(px, py - 50, 0.2);
    assert.ok(Math.abs(Math.hypot(waypoint[0] - px, waypoint[1] - py) - core.maxGoalDistanceM()) < 1e-3, `waypoint used as ${waypoint}`);
  } finally {
    s.free();
  }
});
