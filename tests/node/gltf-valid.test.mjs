// The glTF files the project ships and writes pass Khronos's glTF validator without an error or a warning: the
// committed character (web/public/character.glb, written by `cargo run --example make_character`) and a motion
// exported from the core (MotionClip.toGlb, what the page's "glTF (GLB)" button saves).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { readFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import validator from 'gltf-validator';
import { mixamoBvh } from '../../e2e/bvh-fixture.mjs';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(import.meta.url);
const core = require(join(root, 'pkg', 'node', 'comet.js'));

/** Every issue the validator reports (maxIssues 0: no cap), as "SEVERITY CODE at POINTER: message". */
async function issues(bytes) {
  const report = await validator.validateBytes(new Uint8Array(bytes), { maxIssues: 0 });
  const severity = ['error', 'warning', 'info', 'hint'];
  return {
    errors: report.issues.numErrors,
    warnings: report.issues.numWarnings,
    first: report.issues.messages.slice(0, 5).map((m) => `${severity[m.severity]} ${m.code} at ${m.pointer}: ${m.message}`),
  };
}

test('the committed character has no glTF error or warning', async () => {
  const r = await issues(readFileSync(join(root, 'web', 'public', 'character.glb')));
  assert.equal(r.errors + r.warnings, 0, r.first.join('\n'));
});

test('a motion exported as GLB has no glTF error or warning', async () => {
  const clip = core.MotionClip.fromBvh(new TextEncoder().encode(mixamoBvh(60)));
  try {
    const r = await issues(clip.toGlb());
    assert.equal(r.errors + r.warnings, 0, r.first.join('\n'));
  } finally {
    clip.free();
  }
});
