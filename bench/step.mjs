// Per-frame cost of the full step (model + intention + RGF + forward kinematics) in the WASM build under Node,
// against onnxruntime-node and onnxruntime-web (wasm backend) running the same ONNX file in this process, and
// the native engine, without and with intention guidance; plus the style-GMM fit time of a 10-s clip at K = 50
// in WASM. The engine is the relaxed-SIMD build where Node runs it (as the app picks), the simd128 build beside
// it. Single thread everywhere; the contenders alternate in short blocks (see `contenders`).
// Usage: node bench/step.mjs [--model models] [--frames 2000]. The last line printed is one JSON object.
import { createRequire } from 'node:module';
import { execFileSync } from 'node:child_process';
import { existsSync, readFileSync, readdirSync } from 'node:fs';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { setFlagsFromString } from 'node:v8';
import { hasRelaxedSimd } from '../web/src/relaxed-simd.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const require = createRequire(import.meta.url);
const args = process.argv.slice(2);
const arg = (name, fallback) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : fallback; };
const modelDir = resolve(root, arg('--model', 'models'));
const frames = Number(arg('--frames', '2000'));
const warmup = 200;

const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
const onnxBytes = readFileSync(join(modelDir, 'comet.onnx'));
const metaJson = readFileSync(join(modelDir, 'comet.json'), 'utf8');
const gmmPath = join(modelDir, 'rgf-walk-gmm.json');
const gmmJson = existsSync(gmmPath) ? readFileSync(gmmPath, 'utf8') : undefined;
const golden = JSON.parse(readFileSync(join(modelDir, 'goldens', 'decoder.json'), 'utf8'));

// --- our engine in WASM: the build a browser with relaxed SIMD loads (web/src/core.ts), and the simd128 one ---
// Node 20's V8 has relaxed SIMD behind this flag (Chromium since 114 and Node 22 have it on, and ignore it).
if (!hasRelaxedSimd()) setFlagsFromString('--experimental-wasm-relaxed-simd');
const relaxedPkg = join(root, 'pkg', 'node-relaxed', 'comet.js');
const coreBuild = hasRelaxedSimd() && existsSync(relaxedPkg) ? 'relaxed-simd' : 'simd128';
const simd128Core = require(join(root, 'pkg', 'node', 'comet.js'));
const core = coreBuild === 'relaxed-simd' ? require(relaxedPkg) : simd128Core;
const newStudio = (c) => {
  const s = new c.Studio(onnxBytes, metaJson, gmmJson, new Float32Array(golden.initial.pose), new Float32Array(golden.initial.root), 1n);
  s.setGoal(0, 1000, 0, 0.9, -1); // far away: the feedback stays on for the whole run
  return s;
};
const studio = newStudio(core);
const simd128Studio = coreBuild === 'simd128' ? null : newStudio(simd128Core);
// The paper's step (one decoder pass: the work of one onnxruntime run), then the default intention guidance
// (a second Transformer pass without the intention; the pose MLP is shared).
const defaultGuidance = Array.from(studio.guidance());

// --- the bare decoder in WASM, for the model-only comparison ---
const decoder = new core.DecoderStep(onnxBytes, metaJson);
const s0 = golden.steps[0];
const feed = {
  pose: new Float32Array(s0.pose), intention: new Float32Array(s0.intention.flat()),
  mask: new Float32Array(s0.mask), z: new Float32Array(s0.z),
};

// --- onnxruntime (node and web/wasm), batch 1, one thread ---
// Per frame: one run (the paper's step) and, for guidance, one run of batch 2: the inputs and the same inputs
// with every intention token masked (cheaper here than two runs).
async function ortRunners(ort, options) {
  const session = await ort.InferenceSession.create(onnxBytes, options);
  const tensors = {
    pose: new ort.Tensor('float32', feed.pose, [1, 265]),
    intention: new ort.Tensor('float32', feed.intention, [1, 7, 3]),
    mask: new ort.Tensor('float32', feed.mask, [1, 7]),
    z: new ort.Tensor('float32', feed.z, [1, 64]),
  };
  const twice = (a) => { const x = new Float32Array(a.length * 2); x.set(a); x.set(a, a.length); return x; };
  const masks = new Float32Array(14);
  masks.set(feed.mask);
  const withGoalFree = {
    pose: new ort.Tensor('float32', twice(feed.pose), [2, 265]),
    intention: new ort.Tensor('float32', twice(feed.intention), [2, 7, 3]),
    mask: new ort.Tensor('float32', masks, [2, 7]),
    z: new ort.Tensor('float32', twice(feed.z), [2, 64]),
  };
  return { plain: () => session.run(tensors), guided: () => session.run(withGoalFree) };
}
const ortNode = require('onnxruntime-node');
const node = await ortRunners(ortNode, { executionProviders: ['cpu'], intraOpNumThreads: 1, interOpNumThreads: 1 });
const ortWeb = require('onnxruntime-web');
ortWeb.env.wasm.numThreads = 1;
const web = await ortRunners(ortWeb, { executionProviders: ['wasm'] });

// Every contender runs in short blocks, round after round, so all of them see the same machine: a busy host
// slows them alike and their ratios hold (one long block each made the ratios swing by ±20 % here).
const contenders = {
  engine_wasm_ms: { before: () => studio.setGuidance(0, 0), run: () => studio.step(1) },
  engine_wasm_guided_ms: { before: () => studio.setGuidance(defaultGuidance[0], defaultGuidance[1]), run: () => studio.step(1) },
  decoder_wasm_ms: { run: () => decoder.run(feed.pose, feed.intention, feed.mask, feed.z) },
  ...(simd128Studio && {
    engine_wasm_simd128_ms: { before: () => simd128Studio.setGuidance(0, 0), run: () => simd128Studio.step(1) },
    engine_wasm_simd128_guided_ms: {
      before: () => simd128Studio.setGuidance(defaultGuidance[0], defaultGuidance[1]),
      run: () => simd128Studio.step(1),
    },
  }),
  ort_node_ms: { run: node.plain, async: true },
  ort_node_guided_ms: { run: node.guided, async: true },
  ort_web_ms: { run: web.plain, async: true },
  ort_web_guided_ms: { run: web.guided, async: true },
};
const rounds = 20;
const block = Math.max(1, Math.round(frames / rounds));
const times = Object.fromEntries(Object.keys(contenders).map((k) => [k, []]));
for (let round = -1; round < rounds; round++) {
  for (const [name, c] of Object.entries(contenders)) {
    c.before?.();
    for (let i = 0; i < (round < 0 ? warmup : block); i++) {
      const t = performance.now();
      if (c.async) await c.run(); else c.run();
      if (round >= 0) times[name].push(performance.now() - t);
    }
  }
}
studio.setGuidance(defaultGuidance[0], defaultGuidance[1]);
const diag = studio.diagnostics().slice();

// --- native engine (the CLI) ---
let nativeMs = null, nativeGuidedMs = null;
const cli = join(root, 'wasm', 'target', 'release', 'comet');
if (existsSync(cli)) {
  const out = execFileSync(cli, ['bench-step', '--model', modelDir, '--frames', String(frames)], { encoding: 'utf8' });
  const native = JSON.parse(out.trim().split('\n').pop());
  nativeMs = native.engine_native_ms;
  nativeGuidedMs = native.engine_native_guided_ms ?? null;
}

// --- style fit (the walk mixture adapted; K = 50 for a fit from scratch) on a 10-s clip (a real one when the mocap is there, else the engine's own) ---
let clip = null;
let clipSource = 'generated';
const mocap = process.env.COMET_MOCAP_DIR;
const bandai = mocap && join(mocap, 'bandai-namco-2', 'dataset', 'Bandai-Namco-Research-Motiondataset-2', 'data');
if (bandai && existsSync(bandai)) {
  const f = readdirSync(bandai).filter((n) => n.includes('_walk_') && n.endsWith('.bvh')).sort()[0];
  clip = core.MotionClip.fromBvh(readFileSync(join(bandai, f)));
  clipSource = f;
}
if (!clip || clip.frameCount < 300) {
  for (let i = 0; i < 300; i++) studio.step(1);
  clip = studio.recentClip(300);
  clipSource = 'generated';
}
const fitFrames = Math.min(300, clip.frameCount);
const fitTimes = [];
let fitReport = null;
for (let i = 0; i < 5; i++) {
  const t = performance.now();
  fitReport = JSON.parse(studio.fitStyle(clip, 0, fitFrames, 50, BigInt(i + 1)));
  fitTimes.push(performance.now() - t);
}

const m = Object.fromEntries(Object.entries(times).map(([k, v]) => [k, median(v)]));
const result = {
  core_build: coreBuild,
  engine_wasm_ms: m.engine_wasm_ms,
  decoder_wasm_ms: m.decoder_wasm_ms,
  engine_native_ms: nativeMs,
  ort_node_ms: m.ort_node_ms,
  ort_web_ms: m.ort_web_ms,
  guidance: defaultGuidance,
  engine_wasm_guided_ms: m.engine_wasm_guided_ms,
  engine_native_guided_ms: nativeGuidedMs,
  ort_node_guided_ms: m.ort_node_guided_ms,
  ort_web_guided_ms: m.ort_web_guided_ms,
  // The simd128 build (browsers without relaxed SIMD), where the one above is the relaxed-SIMD build.
  engine_wasm_simd128_ms: m.engine_wasm_simd128_ms ?? null,
  engine_wasm_simd128_guided_ms: m.engine_wasm_simd128_guided_ms ?? null,
  // onnxruntime's time over ours, same work, same rounds (the targets: 3 for web, 2 for node).
  speedup: {
    ort_web: m.ort_web_ms / m.engine_wasm_ms,
    ort_node: m.ort_node_ms / m.engine_wasm_ms,
    ort_web_guided: m.ort_web_guided_ms / m.engine_wasm_guided_ms,
    ort_node_guided: m.ort_node_guided_ms / m.engine_wasm_guided_ms,
  },
  gmm_fit_ms: median(fitTimes),
  gmm_fit: {
    frames: fitFrames, clip: clipSource, method: fitReport.method_used, components_kept: fitReport.components_kept,
    effective_components: fitReport.effective_components, log_likelihood: fitReport.log_likelihood,
  },
  rgf: Boolean(gmmJson),
  feedback_active_during_bench: diag[28] === 1,
  frames,
  rounds,
};
console.log(`engine (WASM ${coreBuild}, full step) ${result.engine_wasm_ms.toFixed(3)} ms; decoder only ${result.decoder_wasm_ms.toFixed(3)} ms`
  + (simd128Studio ? `; simd128 build ${result.engine_wasm_simd128_ms.toFixed(3)} ms, guided ${result.engine_wasm_simd128_guided_ms.toFixed(3)} ms` : ''));
console.log(`onnxruntime-node ${result.ort_node_ms.toFixed(3)} ms; onnxruntime-web ${result.ort_web_ms.toFixed(3)} ms; native ${nativeMs?.toFixed(3)} ms`);
console.log(`with guidance ${defaultGuidance.join('/')}: engine (WASM) ${result.engine_wasm_guided_ms.toFixed(3)} ms; `
  + `onnxruntime-node, batch 2 ${result.ort_node_guided_ms.toFixed(3)} ms; onnxruntime-web, batch 2 ${result.ort_web_guided_ms.toFixed(3)} ms; `
  + `native ${nativeGuidedMs?.toFixed(3)} ms`);
console.log(`style fit (${fitReport.method_used}, ${fitFrames} frames: ${fitReport.components_kept} components kept, ${fitReport.effective_components.toFixed(1)} effective) ${result.gmm_fit_ms.toFixed(1)} ms`);
const x = (v) => `${v.toFixed(2)}×`;
console.log(`onnxruntime / engine (WASM): web ${x(result.speedup.ort_web)}, node ${x(result.speedup.ort_node)}; `
  + `guided: web ${x(result.speedup.ort_web_guided)}, node ${x(result.speedup.ort_node_guided)} (${rounds} interleaved rounds)`);
console.log(JSON.stringify(result));
