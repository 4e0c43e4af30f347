// The diagnostics layout has two homes: Rust writes `Studio.diagnostics()` (`publish` and `DIAGNOSTICS_LEN` in
// wasm/src/web.rs) and the page reads it through web/src/diagnostics-layout.js. These tests keep them in
// agreement: once on the Rust source (every field's range as written), once on the WASM build (each field
// holds what its name says).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { DIAG, DIAGNOSTICS_FIELDS, DIAGNOSTICS_LEN, GOAL_SLOTS, INTENTION_TOKENS, TOKEN_DIMS } from '../../web/src/diagnostics-layout.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const webRs = readFileSync(join(root, 'wasm', 'src', 'web.rs'), 'utf8');

/** The page's field for each value `publish` writes, by the Rust expression it writes. */
const RUST_SOURCES = [
  ['d.intention.tokens_flat()', 'intention'],
  ['d.intention.mask', 'mask'],
  ['d.feedback.active', 'feedbackActive'],
  ['d.feedback.component', 'component'],
  ['d.feedback.mahalanobis', 'mahalanobis'],
  ['d.goal_distances_m', 'goalDistances'],
  ['d.waypoint', 'waypoint'],
  ['recovered_steps', 'recovered'],
  ['d.onset_weight', 'onsetWeight'],
];

/** The body of `fn name` in `source` (to the first line that closes it at the same indent). */
function fnBody(source, name) {
  const m = new RegExp(`\\n( *)(?:pub )?fn ${name}\\b[^{]*\\{`).exec(source);
  assert.ok(m, `fn ${name} not found in wasm/src/web.rs: update this test with the new home of the layout`);
  const start = m.index + m[0].length;
  const end = source.indexOf(`\n${m[1]}}`, start);
  return source.slice(start, end);
}

/** Every `out[a..b]` (or `out[..b]`) / `out[i]` write of `publish`: [start, end, the Rust expression written]. */
function rustWrites() {
  const body = fnBody(webRs, 'publish');
  const writes = [];
  for (const m of body.matchAll(/out\[(\d*)\.\.(\d+)\]\.copy_from_slice\(&?([^;]+)\);/g)) writes.push([Number(m[1] || 0), Number(m[2]), m[3]]);
  for (const m of body.matchAll(/out\[(\d+)\]\s*=\s*([^;]+);/g)) writes.push([Number(m[1]), Number(m[1]) + 1, m[2]]);
  return writes.sort((a, b) => a[0] - b[0]);
}

test('the page derives its offsets from the field lengths', () => {
  let at = 0;
  for (const [name, len] of Object.entries(DIAGNOSTICS_FIELDS)) {
    assert.equal(DIAG[name], at, name);
    at += len;
  }
  assert.equal(DIAGNOSTICS_LEN, at);
  assert.equal(DIAGNOSTICS_FIELDS.intention, INTENTION_TOKENS * TOKEN_DIMS);
});

test('DIAGNOSTICS_LEN in web.rs is the page\'s length', () => {
  const m = /pub const DIAGNOSTICS_LEN: usize = ([^;]+);/.exec(webRs);
  assert.ok(m, 'DIAGNOSTICS_LEN not found in wasm/src/web.rs');
  assert.match(m[1], /^[\d\s+]+$/, `DIAGNOSTICS_LEN is no longer a sum of numbers (${m[1]}): update this test`);
  const rustLen = m[1].split('+').reduce((sum, n) => sum + Number(n), 0);
  assert.equal(rustLen, DIAGNOSTICS_LEN);
});

test('each field publish writes sits where the page reads it, and the writes cover the array once', () => {
  const writes = rustWrites();
  const seen = new Set();
  let covered = 0;
  for (const [start, end, expr] of writes) {
    const entry = RUST_SOURCES.find(([source]) => expr.includes(source));
    assert.ok(entry, `publish writes out[${start}..${end}] from \`${expr}\`, which the page has no field for`);
    const field = entry[1];
    assert.ok(!seen.has(field), `${field} written twice`);
    seen.add(field);
    assert.deepEqual([start, end], [DIAG[field], DIAG[field] + DIAGNOSTICS_FIELDS[field]], `${field} (Rust: \`${expr}\`)`);
    assert.equal(start, covered, `a gap or overlap before out[${start}]`);
    covered = end;
  }
  assert.deepEqual([...seen].sort(), Object.keys(DIAGNOSTICS_FIELDS).sort(), 'every field of the page is written');
  assert.equal(covered, DIAGNOSTICS_LEN);
});

test('web.rs reads its own diagnostics only at the start of a one-float field', () => {
  const starts = new Set(Object.entries(DIAGNOSTICS_FIELDS).filter(([, len]) => len === 1).map(([name]) => DIAG[name]));
  for (const m of webRs.matchAll(/self\.diagnostics(?:\.get\((\d+)\)|\[(\d+)\])/g)) {
    const index = Number(m[1] ?? m[2]);
    assert.ok(starts.has(index), `web.rs reads diagnostics[${index}], which is no one-float field of the page`);
  }
});

// On the build: each field holds what the page takes it for.
const require = createRequire(import.meta.url);
const modelDir = process.env.COMET_MODEL_DIR || join(root, 'models');
const haveModel = existsSync(join(modelDir, 'comet.onnx')) && existsSync(join(modelDir, 'comet.json'));
const SKIP = 'no model: comet.onnx and comet.json are not in models/ (set COMET_MODEL_DIR)';
const referencePath = join(modelDir, 'rgf-walk-gmm.json');

function studio() {
  const core = require(join(root, 'pkg', 'node', 'comet.js'));
  const keyframes = JSON.parse(readFileSync(join(root, 'models', 'keyframes.json'), 'utf8')).keyframes;
  const standing = keyframes.find((k) => k.name === 'standing');
  return new core.Studio(readFileSync(join(modelDir, 'comet.onnx')), readFileSync(join(modelDir, 'comet.json'), 'utf8'),
    undefined, new Float32Array(standing.pose), new Float32Array(standing.root), 1n);
}

const field = (d, name) => Array.from(d.subarray(DIAG[name], DIAG[name] + DIAGNOSTICS_FIELDS[name]));
const ARROW_FLOATS = 7;

test('on the build, each diagnostics field holds what its name says', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  assert.equal(s.diagnostics().slice().length, DIAGNOSTICS_LEN);
  const p = s.positions().slice();
  const ticked = [1, 0, 0, 0, 1, 1];
  s.setClickGoals(p[0] + 4, p[1] + 1, new Uint8Array(ticked), new Float32Array([p[2], 0, 0, 0, 1.1, 1.3]));
  s.step(1);
  const d = s.diagnostics().slice();
  assert.equal(d.length, DIAGNOSTICS_LEN);

  // The mask: the ticked joints, and the tokens the core draws arrows for.
  const mask = field(d, 'mask');
  assert.deepEqual(mask.slice(0, GOAL_SLOTS), ticked);
  const arrows = s.intentionArrows();
  const arrowTokens = Array.from({ length: arrows.length / ARROW_FLOATS }, (_, i) => arrows[i * ARROW_FLOATS]);
  assert.deepEqual(arrowTokens, mask.flatMap((m, token) => (m ? [token] : [])));

  // The intention tokens: each active joint token's length is its arrow's (the arrow is the token in the
  // world); the facing arrow is drawn unit length.
  const tokens = field(d, 'intention');
  arrowTokens.forEach((token, i) => {
    if (token >= GOAL_SLOTS) return;
    const v = tokens.slice(token * TOKEN_DIMS, (token + 1) * TOKEN_DIMS);
    const a = arrows.subarray(i * ARROW_FLOATS + 1, (i + 1) * ARROW_FLOATS);
    const arrowLength = Math.hypot(a[3] - a[0], a[4] - a[1], a[5] - a[2]);
    assert.ok(Math.abs(Math.hypot(...v) - arrowLength) < 1e-4, `token ${token}: |v| ${Math.hypot(...v)}, arrow ${arrowLength}`);
  });

  // Goal distances: metres where there is a goal, NaN elsewhere; the pelvis is about 4 m from its goal.
  const distances = field(d, 'goalDistances');
  distances.forEach((dist, slot) => assert.equal(Number.isFinite(dist), ticked[slot] === 1, `slot ${slot}: ${dist}`));
  assert.ok(distances[0] > 3 && distances[0] < 5, `pelvis ${distances[0]} m from its goal`);

  // No reference yet: no feedback, no component, no distance to one.
  assert.equal(d[DIAG.feedbackActive], 0);
  assert.equal(d[DIAG.component], -1);
  assert.ok(Number.isNaN(d[DIAG.mahalanobis]), `Mahalanobis ${d[DIAG.mahalanobis]}`);
  assert.equal(d[DIAG.waypoint], 0);
  assert.equal(d[DIAG.recovered], 0);
  // No onset guidance by default.
  assert.deepEqual(Array.from(s.onsetGuidance()), [0, 0]);
  assert.equal(d[DIAG.onsetWeight], 0);
});

test('on the build, onset guidance is in full just after new goals and gone a second later', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  s.setOnsetGuidance(3, 0.5);
  assert.deepEqual(Array.from(s.onsetGuidance()), [3, 0.5]);
  const p = s.positions().slice();
  s.setClickGoals(p[0] + 3, p[1], new Uint8Array([1, 0, 0, 0, 0, 0]), new Float32Array([p[2], 0, 0, 0, 0, 0]));
  s.step(1);
  assert.equal(s.diagnostics()[DIAG.onsetWeight], 1);
  s.step(30);
  assert.equal(s.diagnostics()[DIAG.onsetWeight], 0);
  // Bad weights are clamped, not taken.
  s.setOnsetGuidance(Number.NaN, 99);
  assert.deepEqual(Array.from(s.onsetGuidance()), [0, 8]);
});

test('on the build, the intention gain magnifies a near goal in the tokens, leaves a far one, and is clamped', (t) => {
  if (!haveModel) return t.skip(SKIP);
  // The pelvis token after one step toward a pelvis goal `ahead` metres along x, at `gain`.
  const token = (ahead, gain) => {
    const s = studio();
    s.setIntentionGain(gain);
    const p = s.positions().slice();
    s.setClickGoals(p[0] + ahead, p[1], new Uint8Array([1, 0, 0, 0, 0, 0]), new Float32Array([p[2], 0, 0, 0, 0, 0]));
    s.step(1);
    return Math.hypot(...field(s.diagnostics(), 'intention').slice(0, TOKEN_DIMS));
  };
  // 5 cm reads as 15 cm at gain 3 (WANDR's feature 1 − e^(−d)); 4 m reads within 2 % of the paper's.
  const near = token(0.05, 3) / token(0.05, 1);
  assert.ok(Math.abs(near - (1 - Math.exp(-0.15)) / (1 - Math.exp(-0.05))) < 0.01, `near ratio ${near}`);
  const far = token(4, 3) / token(4, 1);
  assert.ok(far > 1 && far < 1.02, `far ratio ${far}`);
  const s = studio();
  assert.equal(s.intentionGain(), 2, "the engine's default (engine.rs DEFAULT_INTENTION_GAIN)");
  s.setIntentionGain(99);
  assert.equal(s.intentionGain(), 10);
  s.setIntentionGain(Number.NaN);
  assert.equal(s.intentionGain(), 2, 'non-finite is the default');
  s.setIntentionGain(0.5);
  assert.equal(s.intentionGain(), 1, "below the paper's is the paper's");
});

test('on the build, the pull toward a captured style has its own alpha, clamped, kept by setFeedback', (t) => {
  if (!haveModel) return t.skip(SKIP);
  const s = studio();
  assert.ok(Math.abs(s.styleAlpha() - 0.05) < 1e-6, `style alpha ${s.styleAlpha()}`);
  s.setStyleAlpha(2);
  assert.equal(s.styleAlpha(), 1);
  s.setStyleAlpha(Number.NaN);
  assert.ok(Math.abs(s.styleAlpha() - 0.05) < 1e-6);
  s.setFeedback(true, 0.02, 1);
  assert.ok(Math.abs(s.styleAlpha() - 0.05) < 1e-6, 'setFeedback keeps the style alpha');
});

test('on the build, the feedback fields follow the default reference', (t) => {
  if (!haveModel || !existsSync(referencePath)) return t.skip('no model or no rgf-walk-gmm.json in models/');
  const s = studio();
  s.setDefaultReference(readFileSync(referencePath, 'utf8'));
  const p = s.positions().slice();
  // A goal well beyond d_goal keeps the feedback on.
  s.setClickGoals(p[0] + 6, p[1], new Uint8Array([1, 0, 0, 0, 0, 0]), new Float32Array([p[2], 0, 0, 0, 0, 0]));
  s.step(2);
  const d = s.diagnostics().slice();
  assert.equal(d[DIAG.feedbackActive], 1);
  const k = d[DIAG.component];
  assert.ok(Number.isInteger(k) && k >= 0 && k < s.referenceComponents, `component ${k} of ${s.referenceComponents}`);
  assert.ok(Number.isFinite(d[DIAG.mahalanobis]) && d[DIAG.mahalanobis] >= 0, `Mahalanobis ${d[DIAG.mahalanobis]}`);
});
