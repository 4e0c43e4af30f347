// Style-fit time in WASM: what the page's style worker runs (`StyleFitter.fit`: the walk mixture MAP-adapted to
// the clip, web/src/style-worker.ts) on the first 10 s (300 frames) of every Bandai-Namco dataset-1 walk clip,
// in the relaxed-SIMD build where Node runs it (as the page picks) and in the simd128 build. Single thread.
// Usage: node bench/style-fit.mjs --data MOCAP/styles/bandai-namco-1 [--model models] [--fits 7] [--frames 300]
// The last line printed is one JSON object.
import { createRequire } from 'node:module';
import { existsSync, readFileSync, readdirSync } from 'node:fs';
import { basename, join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { setFlagsFromString } from 'node:v8';
import { hasRelaxedSimd } from '../web/src/relaxed-simd.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const require = createRequire(import.meta.url);
const args = process.argv.slice(2);
const arg = (name, fallback) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : fallback; };
const data = arg('--data');
if (!data || !existsSync(data)) {
  console.error('usage: node bench/style-fit.mjs --data DIR (the folder of dataset-1_walk_STYLE_001.bvh files)');
  process.exit(2);
}
const modelDir = resolve(root, arg('--model', 'models'));
const fits = Number(arg('--fits', '7'));
const maxFrames = Number(arg('--frames', '300'));
const walkJson = readFileSync(join(modelDir, 'rgf-walk-gmm.json'), 'utf8');

// Node 20's V8 has relaxed SIMD behind this flag (Chromium since 114 and Node 22 have it on).
if (!hasRelaxedSimd()) setFlagsFromString('--experimental-wasm-relaxed-simd');
const builds = [['simd128', join(root, 'pkg', 'node', 'comet.js')]];
const relaxedPkg = join(root, 'pkg', 'node-relaxed', 'comet.js');
if (hasRelaxedSimd() && existsSync(relaxedPkg)) builds.unshift(['relaxed-simd', relaxedPkg]);

// The clips anywhere under --data (as `comet eval --protocol style` finds them).
const findClips = (dir) => readdirSync(dir, { withFileTypes: true }).flatMap((e) => {
  if (e.isDirectory()) return findClips(join(dir, e.name));
  return /^dataset-1_walk_.+_001\.bvh$/.test(e.name) ? [join(dir, e.name)] : [];
});
const files = findClips(data).sort((a, b) => basename(a).localeCompare(basename(b)));
if (files.length === 0) {
  console.error(`no dataset-1_walk_*_001.bvh in ${data}`);
  process.exit(2);
}
const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
const rows = [];
for (const [build, pkg] of builds) {
  const core = require(pkg);
  const fitter = new core.StyleFitter(walkJson);
  for (const file of files) {
    const clip = core.MotionClip.fromBvh(readFileSync(file));
    const frames = Math.min(maxFrames, clip.frameCount);
    const times = [];
    for (let i = 0; i < fits; i++) {
      const t = performance.now();
      fitter.fit(clip, 0, frames, 50, BigInt(i + 1));
      times.push(performance.now() - t);
    }
    const report = JSON.parse(fitter.lastReport);
    rows.push({
      build, clip: basename(file).replace(/^dataset-1_walk_|_001\.bvh$/g, ''), frames,
      median_ms: median(times), min_ms: Math.min(...times), max_ms: Math.max(...times),
      method: report.method_used, components_kept: report.components_kept,
      effective_components: report.effective_components,
    });
    clip.free();
  }
  fitter.free();
}
for (const r of rows) {
  console.log(`${r.build.padEnd(12)} ${r.clip.padEnd(14)} ${String(r.frames).padStart(3)} frames: `
    + `${r.median_ms.toFixed(1)} ms (${r.min_ms.toFixed(1)}–${r.max_ms.toFixed(1)}), ${r.method}, `
    + `K ${r.components_kept}, effective ${r.effective_components.toFixed(1)}`);
}
const summary = Object.fromEntries(builds.map(([build]) => {
  const mine = rows.filter((r) => r.build === build);
  return [build, { median_of_medians_ms: median(mine.map((r) => r.median_ms)), max_median_ms: Math.max(...mine.map((r) => r.median_ms)) }];
}));
console.log(JSON.stringify({ fits, max_frames: maxFrames, summary, rows }));
