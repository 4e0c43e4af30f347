// Node tests on the WASM build of the core (built by `scripts/build-wasm.sh node` into pkg/node).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { execFileSync } from 'node:child_process';
import { existsSync, readdirSync, readFileSync, mkdtempSync, rmSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { tmpdir } from 'node:os';
import { fileURLToPath } from 'node:url';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));

// A small Mixamo-named rig, Y-up, centimetres, two frames: the second bends the left elbow by 90 degrees.
function mixamoBvh() {
  const j = (name, off, body, ind) =>
    `${ind}JOINT mixamorig:${name}\n${ind}{\n${ind}  OFFSET ${off}\n${ind}  CHANNELS 3 Zrotation Xrotation Yrotation\n${body}${ind}}\n`;
  const end = (ind, off) => `${ind}End Site\n${ind}{\n${ind}  OFFSET ${off}\n${ind}}\n`;
  const arm = (s, x) =>
    j(`${s}Shoulder`, `${x * 4} 12 0`,
      j(`${s}Arm`, `${x * 10} 0 0`,
        j(`${s}ForeArm`, `${x * 26} 0 0`,
          j(`${s}Hand`, `${x * 24} 0 0`, end('          ', `${x * 8} 0 0`), '        '), '      '), '    '), '  ');
  const leg = (s, x) =>
    j(`${s}UpLeg`, `${x * 9} -6 0`,
      j(`${s}Leg`, '0 -42 0',
        j(`${s}Foot`, '0 -42 0',
          j(`${s}ToeBase`, '0 -7 11', end('        ', '0 0 5'), '      '), '    '), '  '), '  ');
  // Mixamo: the character's left is +X in Y-up files.
  const spine = j('Spine', '0 10 0', j('Spine1', '0 12 0', j('Spine2', '0 12 0',
    j('Neck', '0 14 0', j('Head', '0 10 0', end('            ', '0 18 0'), '          '), '        ') +
    arm('Left', 1) + arm('Right', -1), '      '), '    '), '  ');
  const hierarchy = `HIERARCHY\nROOT mixamorig:Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n${spine}${leg('Left', 1)}${leg('Right', -1)}}\n`;
  const channels = (hierarchy.match(/CHANNELS (\d)/g) || []).reduce((n, c) => n + Number(c.split(' ')[1]), 0);
  const frame = (elbow) => {
    const values = new Array(channels).fill(0);
    values[1] = 98;
    // Channel index of LeftForeArm's Zrotation: root 6, Spine/Spine1/Spine2/Neck/Head 3 each, LeftShoulder, LeftArm.
    values[6 + 5 * 3 + 2 * 3] = elbow;
    return values.join(' ');
  };
  return `${hierarchy}MOTION\nFrames: 2\nFrame Time: 0.0333333\n${frame(0)}\n${frame(90)}\n`;
}

test('joint names are the canonical rig', () => {
  const names = core.jointNames();
  assert.equal(names.length, 22);
  assert.equal(names[0], 'pelvis');
  assert.equal(names[21], 'right_wrist');
});

test('a Mixamo BVH imports, retargets and crosses as a Float32Array', () => {
  const clip = core.MotionClip.fromBvh(new TextEncoder().encode(mixamoBvh()));
  const info = JSON.parse(clip.info());
  assert.equal(info.rig, 'mixamo');
  assert.equal(info.units, 'Centimetres');
  assert.ok(Math.abs(clip.fps - 30) < 1e-3, `fps ${clip.fps}`);
  const p = clip.positions();
  assert.ok(p instanceof Float32Array);
  assert.equal(p.length, clip.frameCount * 22 * 3);
  assert.ok(p.every(Number.isFinite));
  // Z-up: the head joint is the highest of the canonical joints and about 1.3-1.5 m up once scaled.
  const head = p[15 * 3 + 2];
  for (let j = 0; j < 22; j++) assert.ok(p[j * 3 + 2] <= head + 1e-6);
  assert.ok(head > 1.1 && head < 1.7, `head at ${head}`);
  // The exported BVH parses again.
  const again = core.MotionClip.fromBvh(new TextEncoder().encode(clip.toBvh()));
  assert.equal(again.frameCount, clip.frameCount);
});

test('a malformed BVH throws an Error that names the line', () => {
  const broken = mixamoBvh().replace('CHANNELS 3 Zrotation Xrotation Yrotation', 'CHANNELS 3 Zrotation Xrotation');
  assert.throws(() => core.MotionClip.fromBvh(new TextEncoder().encode(broken)), /line \d+/);
  assert.throws(() => core.MotionClip.fromBvh(new Uint8Array([0, 159, 146, 150, 1, 2, 3])), Error);
  assert.throws(() => core.MotionClip.fromBvh(new Uint8Array()), Error);
});

test('WASM and the native CLI agree on real clips', (t) => {
  const mocap = process.env.COMET_MOCAP_DIR;
  const cli = join(root, 'wasm', 'target', 'release', 'comet');
  if (!mocap || !existsSync(mocap)) return t.skip('COMET_MOCAP_DIR not set (real mocap absent)');
  if (!existsSync(cli)) return t.skip('native CLI not built (run the Rust tier first)');
  const dir = join(mocap, 'bandai-namco-2', 'dataset', 'Bandai-Namco-Research-Motiondataset-2', 'data');
  const files = readdirSync(dir).filter((f) => f.endsWith('.bvh')).sort().slice(0, 3);
  const scratch = mkdtempSync(join(tmpdir(), 'comet-node-'));
  try {
    for (const f of files) {
      const out = join(scratch, 'p.json');
      execFileSync(cli, ['positions', join(dir, f), '-o', out], { stdio: 'ignore' });
      const native = JSON.parse(readFileSync(out, 'utf8'));
      const clip = core.MotionClip.fromBvh(readFileSync(join(dir, f)));
      const p = clip.positions();
      assert.equal(native.frames.length, clip.frameCount, f);
      let worst = 0;
      native.frames.forEach((frame, i) =>
        frame.forEach((xyz, j) => xyz.forEach((v, k) => (worst = Math.max(worst, Math.abs(v - p[(i * 22 + j) * 3 + k]))))));
      // 1 mm: foot planting's knee solve near a straight leg amplifies last-bit differences between the
      // native and wasm float math (libm trig, SIMD sums) to a few tenths of a millimetre.
      assert.ok(worst < 1e-3, `${f}: native and wasm positions differ by ${worst} m`);
    }
  } finally {
    rmSync(scratch, { recursive: true, force: true });
  }
});
