// End-to-end tests of the app in Debian's Chromium (playwright-core, headless), once with WebGPU and once with
// WebGL2 only, on the static build (web/dist) served under a deep subpath as a static host would serve it.
// Simulated time goes through the page's test hook (`window.__comet.stepFrames`), never the clock.
// Needs the WASM build in web/pkg with the model in web/public/models (scripts/build-wasm.sh web).
import { test, describe, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { execFileSync } from 'node:child_process';
import { join } from 'node:path';
import { chromium } from 'playwright-core';
import { mixamoBvh } from './bvh-fixture.mjs';
import { DIAG } from '../web/src/diagnostics-layout.js';
import { BACKENDS, artifacts, buildSite, chromiumPath, openApp as openAt, root } from './static-site.mjs';

let site;
let baseUrl;
const timings = {};

before(async () => {
  mkdirSync(artifacts, { recursive: true });
  site = await buildSite();
  baseUrl = site.url;
});

after(async () => {
  await site?.close();
  writeFileSync(join(artifacts, 'timings.json'), JSON.stringify(timings, null, 2));
  console.log('[e2e] timings', JSON.stringify(timings));
});

const openApp = (page) => openAt(page, baseUrl);

for (const backend of BACKENDS) {
  describe(`app on ${backend.name}`, () => {
    let browser, context, page;
    let started = 0;
    const t = (timings[backend.name] = {});

    before(async () => {
      started = Date.now();
      browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: backend.flags });
      context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1400, height: 1000 } });
      page = await context.newPage();
      page.on('pageerror', (e) => console.log(`[${backend.name}] page error: ${e.message}`));
      page.on('console', (m) => { if (m.type() === 'error') console.log(`[${backend.name}] console error: ${m.text()}`); });
    });

    after(async () => {
      await browser?.close();
      t.totalSecs = (Date.now() - started) / 1000;
    });

    test('the page loads and picks the expected view', async () => {
      await openApp(page);
      const info = await page.evaluate(async () => {
        const adapter = navigator.gpu ? await navigator.gpu.requestAdapter() : null;
        const gl = document.createElement('canvas').getContext('webgl2');
        return { adapter: !!adapter, webgl2: !!gl, backend: window.__comet.backend, gpuBuild: window.__comet.gpuBuild, coreBuild: window.__comet.coreBuild, tti: window.__comet.tti };
      });
      t.timeToInteractiveMs = Math.round(info.tti);
      t.startup = await page.evaluate(() => Object.fromEntries(Object.entries(window.__comet.startup).map(([k, v]) => [k, Math.round(v)])));
      t.view = info.backend;
      if (backend.name === 'WebGPU') assert.ok(info.adapter, 'a WebGPU adapter is offered with the WebGPU flags');
      else assert.ok(!info.adapter && info.webgl2, 'only WebGL2 is offered without the WebGPU flags');
      // The wgpu view reports the API it got; a build without the renderer uses the 2D canvas view.
      assert.equal(info.backend, info.gpuBuild ? backend.name : '2D canvas');
      // Chromium has relaxed SIMD (since 114): the fused multiply-add build of the core is the one that runs.
      assert.equal(info.coreBuild, 'relaxed-simd');
      t.coreBuild = info.coreBuild;
      await page.screenshot({ path: join(artifacts, `${backend.name}-loaded.png`) });
    });

    // The page's defaults: the paper's plain decoder step, no guidance.
    test('a floor click brings the pelvis within 20 cm of the target in under 10 simulated seconds', async () => {
      const box = await page.locator('#stage canvas[aria-label]:not([hidden])').boundingBox();
      // The default reference arrives after the first frame; start once it is in (or known missing).
      await page.waitForFunction(() => window.__comet.referenceState !== 'loading', null, { timeout: 30_000, polling: 100 });
      await page.evaluate(() => window.__comet.reset());
      const before = await page.evaluate(() => window.__comet.pelvis());
      // A point on the floor to the right of and in front of the character.
      await page.mouse.click(box.x + box.width * 0.68, box.y + box.height * 0.7);
      const target = await page.evaluate(() => window.__comet.lastTarget());
      assert.ok(target, 'the click hit the floor');
      const away = Math.hypot(target[0] - before[0], target[1] - before[1]);
      assert.ok(away > 0.5 && away < 5, `target ${away.toFixed(2)} m away`);
      let reachedAt = -1;
      let closest = Infinity;
      for (let frame = 0; frame < 300 && reachedAt < 0; frame += 10) {
        const p = await page.evaluate(() => window.__comet.stepFrames(10));
        const d = Math.hypot(p[0] - target[0], p[1] - target[1]);
        closest = Math.min(closest, d);
        if (d < 0.2) reachedAt = frame + 10;
      }
      t.goalTargetM = Number(away.toFixed(2));
      t.goalClosestM = Number(closest.toFixed(3));
      t.goalReachedFrame = reachedAt;
      t.frame = await page.evaluate(() => window.__comet.timings());
      t.stepBenchmark = await page.evaluate(() => window.__comet.benchmark(300));
      await page.screenshot({ path: join(artifacts, `${backend.name}-after-goal.png`) });
      assert.ok(reachedAt > 0, `the pelvis came no closer than ${closest.toFixed(2)} m to a target ${away.toFixed(2)} m away in 300 frames`);
    });

    test('the onset guidance sliders steer the first frames after a click, and only those', async () => {
      await page.evaluate(() => window.__comet.reset());
      const setSlider = (id, value) => page.locator(id).evaluate((h, v) => { h.value = v; h.dispatchEvent(new Event('input')); }, value);
      assert.deepEqual(await page.evaluate(() => window.__comet.onsetGuidance()), [0, 0], 'off by default');
      await setSlider('#onset-path', '3');
      await setSlider('#onset-pose', '0.5');
      assert.deepEqual(await page.evaluate(() => window.__comet.onsetGuidance()), [3, 0.5]);
      assert.equal(await page.textContent('#onset-path-v'), '3.0');
      const box = await page.locator('#stage canvas[aria-label]:not([hidden])').boundingBox();
      await page.mouse.click(box.x + box.width * 0.3, box.y + box.height * 0.75);
      assert.ok(await page.evaluate(() => window.__comet.lastTarget()), 'the click hit the floor');
      const onsetShare = async (frames) => (await page.evaluate((n) => { window.__comet.stepFrames(n); return window.__comet.diagnostics(); }, frames))[DIAG.onsetWeight];
      assert.equal(await onsetShare(1), 1, 'in full just after the click');
      assert.equal(await onsetShare(30), 0, 'gone a second later');
      await setSlider('#onset-path', '0');
      await setSlider('#onset-pose', '0');
      assert.deepEqual(await page.evaluate(() => window.__comet.onsetGuidance()), [0, 0]);
    });

    test('the intention gain slider sets the gain the decoder sees, and the readout says so', async () => {
      const setSlider = (id, value) => page.locator(id).evaluate((h, v) => { h.value = v; h.dispatchEvent(new Event('input')); }, value);
      const initial = await page.evaluate(() => window.__comet.intentionGain());
      assert.equal(Number(await page.inputValue('#intention-gain')), initial, 'the slider starts at the engine\'s gain');
      await setSlider('#intention-gain', '3');
      assert.equal(await page.evaluate(() => window.__comet.intentionGain()), 3);
      assert.equal(await page.textContent('#intention-gain-v'), '3.0');
      await page.waitForFunction(() => document.querySelector('#intention').textContent.includes('offsets ×3.0'), null, { timeout: 5_000 });
      await setSlider('#intention-gain', String(initial));
      assert.equal(await page.evaluate(() => window.__comet.intentionGain()), initial);
    });

    test('the style alpha slider starts at the engine\'s and sets the pull toward a style', async () => {
      const setSlider = (id, value) => page.locator(id).evaluate((h, v) => { h.value = v; h.dispatchEvent(new Event('input')); }, value);
      const initial = await page.evaluate(() => window.__comet.styleAlpha());
      assert.ok(Math.abs(initial - 0.05) < 1e-6, `default ${initial}`);
      assert.ok(Math.abs(Number(await page.inputValue('#style-alpha')) - initial) < 1e-6, 'the slider starts at the engine\'s');
      await setSlider('#style-alpha', '0.1');
      assert.ok(Math.abs(await page.evaluate(() => window.__comet.styleAlpha()) - 0.1) < 1e-6);
      assert.equal(await page.textContent('#style-alpha-v'), '0.100');
      await setSlider('#style-alpha', String(initial));
    });

    // The finishing pass (on by default) walks the body up beside a wrist goal and puts the hand on it.
    test('a click-to-touch right-wrist goal is reached and held within 5 cm for 3 simulated seconds', async () => {
      await page.evaluate(() => window.__comet.reset());
      const pelvis = await page.evaluate(() => window.__comet.pelvis());
      // A floor point half a metre ahead of the standing character (forward: across the hips, crossed with up);
      // the click puts the right wrist's goal a little to the right of it.
      const [lh, rh] = await page.evaluate(() => [window.__comet.joint('left_hip'), window.__comet.joint('right_hip')]);
      const across = [lh[0] - rh[0], lh[1] - rh[1]];
      const norm = Math.hypot(...across);
      const forward = [across[1] / norm, -across[0] / norm];
      const wanted = [pelvis[0] + 0.5 * forward[0], pelvis[1] + 0.5 * forward[1]];
      const slot = (i) => page.locator(`#joints input[type=checkbox][data-slot="${i}"]`);
      for (let i = 1; i < 6; i++) await slot(i).uncheck();
      // Paused, a click only sets a goal where it hits the floor (the pelvis's, cleared by the reset below): click
      // where the view draws the wanted point, then, should rounding miss it, around there.
      const hit = async (x, y) => {
        await page.mouse.click(x, y);
        const p = await page.evaluate(() => window.__comet.lastTarget());
        return p ? Math.hypot(p[0] - wanted[0], p[1] - wanted[1]) : Infinity;
      };
      const drawn = await page.evaluate((w) => window.__comet.clientPixelOf([w[0], w[1], 0]), wanted);
      assert.ok(drawn, 'the wanted floor point is in front of the camera');
      let best = { d: await hit(drawn[0], drawn[1]), x: drawn[0], y: drawn[1] };
      for (let i = -2; i <= 2 && best.d >= 0.1; i++) {
        for (let j = -2; j <= 2; j++) {
          const x = drawn[0] + 4 * i, y = drawn[1] + 4 * j;
          const d = await hit(x, y);
          if (d < best.d) best = { d, x, y };
        }
      }
      assert.ok(best.d < 0.1, `no pixel hits the floor within 10 cm of the wanted point (closest ${best.d.toFixed(2)} m)`);
      await page.evaluate(() => window.__comet.reset());
      await slot(0).uncheck();
      await slot(5).check();
      await page.locator('#joints input[type=range]').nth(5).evaluate((h) => { h.value = '1.2'; h.dispatchEvent(new Event('input')); });
      await page.mouse.click(best.x, best.y);
      const markers = await page.evaluate(() => window.__comet.goals());
      const wrist = markers.findIndex((v, i) => i % 5 === 0 && v === 5);
      assert.ok(wrist >= 0, `the click set a right-wrist goal (${markers})`);
      const goal = markers.slice(wrist + 1, wrist + 4);
      assert.ok(Math.abs(goal[2] - 1.2) < 1e-3, `the goal is at the slider's height: ${goal}`);
      // Every frame's right wrist, stepped in one call (drawing only the last).
      const wrists = await page.evaluate((frames) => {
        const c = window.__comet, j = c.jointNames().indexOf('right_wrist'), all = c.walkFrames(frames), stride = all.length / frames;
        return Array.from({ length: frames }, (_, f) => all.slice(f * stride + 3 * j, f * stride + 3 * j + 3));
      }, 300);
      let reachedAt = -1, run = 0, longest = 0, closest = Infinity;
      for (let frame = 1; frame <= wrists.length; frame++) {
        const w = wrists[frame - 1];
        const d = Math.hypot(w[0] - goal[0], w[1] - goal[1], w[2] - goal[2]);
        closest = Math.min(closest, d);
        if (d <= 0.1 && reachedAt < 0) reachedAt = frame;
        run = d <= 0.05 ? run + 1 : 0;
        longest = Math.max(longest, run);
      }
      t.touchReachedFrame = reachedAt;
      t.touchHeldFrames = longest;
      t.touchClosestM = Number(closest.toFixed(3));
      await page.screenshot({ path: join(artifacts, `${backend.name}-touch.png`) });
      for (let i = 0; i < 6; i++) await (i === 0 ? slot(i).check() : slot(i).uncheck());
      assert.ok(reachedAt > 0, `the wrist came no closer than ${closest.toFixed(3)} m to its goal`);
      assert.ok(longest >= 90, `the wrist stayed within 5 cm for ${longest} frames at most (90 = 3 s)`);
    });

    test('a BVH upload creates a style that survives a reload', async () => {
      const name = `synthetic-${backend.name}`;
      await page.setInputFiles('#file', { name: `${name}.bvh`, mimeType: 'text/plain', buffer: Buffer.from(mixamoBvh(300)) });
      await page.waitForFunction(() => !document.getElementById('trim').hidden, null, { timeout: 20_000, polling: 100 });
      await page.fill('#style-name', name);
      const fitStart = Date.now();
      await page.click('#fit');
      await page.waitForFunction((n) => window.__comet.styles().includes(n), name, { timeout: 30_000, polling: 100 });
      t.styleFitWallMs = Date.now() - fitStart;
      t.styleFitReport = await page.textContent('#fit-progress span');
      assert.equal(await page.evaluate(() => window.__comet.activeStyle()), name);
      await page.screenshot({ path: join(artifacts, `${backend.name}-style.png`) });
      await page.reload();
      await openApp(page);
      await page.waitForFunction((n) => window.__comet.styles().includes(n), name, { timeout: 20_000, polling: 100 });
    });

    test('the style library exports to a file that another browser profile imports', async () => {
      const [lib] = await Promise.all([page.waitForEvent('download'), page.click('#export-lib')]);
      const libPath = join(artifacts, `${backend.name}-styles.json`);
      await lib.saveAs(libPath);
      const names = JSON.parse(readFileSync(libPath, 'utf8')).styles.map((x) => x.name);
      assert.ok(names.includes(`synthetic-${backend.name}`), names.join(', '));
      const fresh = await browser.newContext();
      try {
        const p = await fresh.newPage();
        await openApp(p);
        assert.deepEqual(await p.evaluate(() => window.__comet.styles()), []);
        await p.setInputFiles('#import-lib', libPath);
        await p.waitForFunction((n) => window.__comet.styles().length === n, names.length, { timeout: 20_000, polling: 100 });
        assert.deepEqual(await p.evaluate(() => window.__comet.styles()), names);
      } finally {
        await fresh.close();
      }
    });

    test('recording the live motion makes a style', async () => {
      await page.evaluate(() => window.__comet.stepFrames(30));
      await page.click('#record');
      await page.waitForFunction(() => !document.getElementById('trim').hidden, null, { timeout: 10_000, polling: 100 });
      const name = `recorded-${backend.name}`;
      await page.fill('#style-name', name);
      await page.click('#fit');
      await page.waitForFunction((n) => window.__comet.styles().includes(n), name, { timeout: 30_000, polling: 100 });
      assert.equal(await page.evaluate(() => window.__comet.activeStyle()), name);
    });

    test('an invalid upload shows an error and changes nothing', async () => {
      const stylesBefore = await page.evaluate(() => window.__comet.styles());
      const activeBefore = await page.evaluate(() => window.__comet.activeStyle());
      await page.setInputFiles('#file', { name: 'broken.bvh', mimeType: 'text/plain', buffer: Buffer.from('HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n') });
      await page.waitForFunction(() => document.getElementById('status').classList.contains('error'), null, { timeout: 10_000, polling: 100 });
      const message = await page.textContent('#status');
      assert.match(message, /broken\.bvh: .+/);
      assert.deepEqual(await page.evaluate(() => window.__comet.styles()), stylesBefore);
      assert.equal(await page.evaluate(() => window.__comet.activeStyle()), activeBefore);
      assert.equal(await page.isHidden('#trim'), true, 'no clip opened for trimming');
      await page.screenshot({ path: join(artifacts, `${backend.name}-invalid-upload.png`) });
    });

    test('a user\'s GLB character loads; a file that is not one shows an error and keeps the character', async () => {
      const before = await page.evaluate(() => window.__comet.hasCharacter());
      assert.equal(before, true, 'the committed character is in');
      await page.setInputFiles('#character-file', { name: 'notes.glb', mimeType: 'model/gltf-binary', buffer: Buffer.from('not a glTF binary') });
      await page.waitForFunction(() => /notes\.glb/.test(document.getElementById('status').textContent), null, { timeout: 10_000, polling: 100 });
      assert.match(await page.textContent('#status'), /"notes\.glb" was not loaded: .+/);
      assert.equal(await page.evaluate(() => document.getElementById('status').classList.contains('error')), true);
      assert.equal(await page.evaluate(() => window.__comet.hasCharacter()), true);
      // A real skinned character (ours, as a user would pick it from disk).
      const glb = readFileSync(join(root, 'web', 'public', 'character.glb'));
      await page.setInputFiles('#character-file', { name: 'my-character.glb', mimeType: 'model/gltf-binary', buffer: glb });
      await page.waitForFunction(() => /my-character\.glb/.test(document.getElementById('status').textContent), null, { timeout: 10_000, polling: 100 });
      assert.match(await page.textContent('#status'), /"my-character\.glb" loaded \(\d+ vertices, \d+ triangles\)/);
      assert.equal(await page.evaluate(() => document.getElementById('status').classList.contains('error')), false);
      await page.evaluate(() => window.__comet.stepFrames(1));
      await page.screenshot({ path: join(artifacts, `${backend.name}-character.png`) });
    });

    test('an engine without relaxed SIMD gets the simd128 build, which moves the same', async () => {
      // Two fresh pages, one of them in an engine without relaxed SIMD (it rejects any module using it: here
      // the app's probe). Same seed, same start, default settings once the reference is in.
      const run = async (withoutRelaxed) => {
        const other = await browser.newContext();
        try {
          if (withoutRelaxed) {
            await other.addInitScript(() => {
              const validate = WebAssembly.validate.bind(WebAssembly);
              WebAssembly.validate = (bytes) => {
                const b = new Uint8Array(bytes.buffer ?? bytes, bytes.byteOffset ?? 0, bytes.byteLength);
                for (let i = 0; i + 2 < b.length; i++) if (b[i] === 0xfd && b[i + 1] === 0x85 && b[i + 2] === 0x02) return false;
                return validate(bytes);
              };
            });
          }
          const p = await other.newPage();
          await openApp(p);
          await p.waitForFunction(() => window.__comet.referenceState !== 'loading', null, { timeout: 30_000, polling: 100 });
          await p.evaluate(() => window.__comet.reset());
          return { build: await p.evaluate(() => window.__comet.coreBuild), pelvis: await p.evaluate(() => window.__comet.stepFrames(30)) };
        } finally {
          await other.close();
        }
      };
      const relaxed = await run(false);
      const plain = await run(true);
      assert.equal(relaxed.build, 'relaxed-simd');
      assert.equal(plain.build, 'simd128');
      // The builds differ only in rounding (fused or separate multiply-add).
      const gap = Math.hypot(...plain.pelvis.map((v, i) => v - relaxed.pelvis[i]));
      assert.ok(plain.pelvis.every(Number.isFinite) && gap < 0.01, `pelvis ${plain.pelvis} vs ${relaxed.pelvis}: ${gap} m apart`);
      t.simd128PelvisGapM = gap;
    });

    test('missing model files give a clear message', async () => {
      const other = await browser.newContext();
      try {
        const p = await other.newPage();
        await p.route('**/models/comet.onnx', (r) => r.fulfill({ status: 404, body: 'not found' }));
        await p.goto(baseUrl);
        await p.waitForFunction(() => window.__comet && window.__comet.ready === false, null, { timeout: 60_000, polling: 100 });
        assert.match(await p.textContent('#status'), /model files are missing/);
        assert.equal(await p.evaluate(() => document.getElementById('status').classList.contains('error')), true);
      } finally {
        await other.close();
      }
    });

    test('export writes a BVH that the parser reads back, and a GLB', async () => {
      // The history counts shown frames (under a style's cadence an earlier test may leave, the model's frame
      // counter runs at another rate); it holds at most 60 s, so start it afresh.
      await page.evaluate(() => window.__comet.reset());
      await page.evaluate(() => window.__comet.stepFrames(60));
      const frames = await page.evaluate(() => window.__comet.historyLength());
      assert.equal(frames, 61, 'the start pose and every shown frame are kept');
      const [bvh] = await Promise.all([page.waitForEvent('download'), page.click('#export-bvh')]);
      const bvhPath = join(artifacts, `${backend.name}-export.bvh`);
      await bvh.saveAs(bvhPath);
      const text = readFileSync(bvhPath, 'utf8');
      const parsedFrames = await page.evaluate((s) => window.__comet.bvhFrames(s), text);
      assert.equal(parsedFrames, frames, 'every shown frame and the start pose are exported');
      const cli = join(root, 'wasm', 'target', 'release', 'comet');
      if (existsSync(cli)) {
        const report = JSON.parse(execFileSync(cli, ['bvh-info', bvhPath], { encoding: 'utf8' }));
        assert.equal(report.frames, frames);
        assert.equal(report.rig, 'canonical');
      }
      const [glb] = await Promise.all([page.waitForEvent('download'), page.click('#export-glb')]);
      const glbPath = join(artifacts, `${backend.name}-export.glb`);
      await glb.saveAs(glbPath);
      const bytes = readFileSync(glbPath);
      assert.equal(bytes.toString('latin1', 0, 4), 'glTF');
      assert.equal(bytes.readUInt32LE(8), bytes.length);
      const json = JSON.parse(bytes.toString('utf8', 20, 20 + bytes.readUInt32LE(12)));
      assert.equal(json.animations[0].samplers.length > 0, true);
      assert.equal(json.accessors[0].count, frames);
      const [shot] = await Promise.all([page.waitForEvent('download'), page.click('#screenshot')]);
      await shot.saveAs(join(artifacts, `${backend.name}-screenshot.png`));
      assert.ok(readFileSync(join(artifacts, `${backend.name}-screenshot.png`)).length > 1000);
    });
  });
}
