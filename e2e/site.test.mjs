// End-to-end tests of the page as a public site, in Debian's Chromium (headless), with WebGPU and with WebGL2
// only: the static build (web/dist) served under a deep subpath by a plain static server, a clean console, a
// layout that holds after a BVH upload at a laptop's and a phone's size, the same colours on both backends,
// and the speed readout. The click-to-walk tests of app.test.mjs run on the same kind of server and path.
// Needs the WASM build in web/pkg and the model in web/public/models (scripts/build-wasm.sh web).
import { test, describe, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync, readdirSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { gzipSync } from 'node:zlib';
import { chromium } from 'playwright-core';
import { mixamoBvh } from './bvh-fixture.mjs';
import { BACKENDS, SITE_BASE, artifacts, buildSite, chromiumPath, openApp, root } from './static-site.mjs';

/** Console lines that SwiftShader's adapter prints on its own on every load (the software GPU warns that it is
 * one, and WebGL on it reads the canvas back to composite it); anything else fails the test. */
const SWIFTSHADER_MESSAGES = [
  /Automatic fallback to software WebGL has been deprecated/,
  /GPU stall due to ReadPixels/,
  /WebGPU.*(SwiftShader|software|fallback adapter)/i,
  /No available adapters/,
];
/** The window sizes the layout must hold at: a laptop's and a phone's. */
const VIEWPORTS = [{ name: 'laptop', width: 1280, height: 800 }, { name: 'phone', width: 390, height: 844 }];
/** How long the speed test lets the page run on its own clock, ms. */
const RUN_MS = 4000;
/** Frames simulated before the pose whose pixels both backends must agree on. */
const POSE_FRAMES = 45;
/** The same pose on the two backends may differ by this mean absolute value (share of 255) in the character's box. */
const MAX_MEAN_ABS_DIFF = 0.03;
/** The most a WASM module of the site may weigh gzipped, bytes (the download before the page is interactive). */
const MAX_WASM_GZIP_BYTES = 1_500_000;
/** What the static folder must hold besides the scripts: the page, its icon, the character and the model. */
const SITE_FILES = ['index.html', 'favicon.svg', 'character.glb', 'models/comet.onnx', 'models/comet.json', 'models/keyframes.json', 'models/rgf-walk-gmm.json'];

let site;
const timings = {};
/** The character's pixels on each backend, for the comparison of the second with the first. */
const poses = {};

before(async () => {
  mkdirSync(artifacts, { recursive: true });
  site = await buildSite();
});

after(async () => {
  await site?.close();
  // app.test.mjs writes the file first (the runner goes through e2e/ in order); this adds the site's figures.
  const path = join(artifacts, 'timings.json');
  const all = existsSync(path) ? JSON.parse(readFileSync(path, 'utf8')) : {};
  all.site = timings;
  writeFileSync(path, JSON.stringify(all, null, 2));
  console.log('[e2e] site timings', JSON.stringify(timings));
});

test('the static folder holds the page, both WASM builds, the model and the character, each module at most 1.5 MB gzipped', () => {
  const dist = join(root, 'web', 'dist');
  for (const f of SITE_FILES) assert.ok(existsSync(join(dist, f)), `web/dist/${f}`);
  const modules = readdirSync(join(dist, 'assets')).filter((f) => f.endsWith('.wasm'));
  assert.equal(modules.length, 2, `the simd128 and relaxed-SIMD modules: ${modules.join(', ')}`);
  timings.wasmGzipBytes = {};
  for (const m of modules) {
    const gz = gzipSync(readFileSync(join(dist, 'assets', m)), { level: 9 }).length;
    timings.wasmGzipBytes[m] = gz;
    assert.ok(gz <= MAX_WASM_GZIP_BYTES, `${m}: ${gz} bytes gzipped`);
  }
  // Nothing in the page asks for a path from the root of the host.
  const html = readFileSync(join(dist, 'index.html'), 'utf8');
  assert.deepEqual([...html.matchAll(/(?:src|href)="(\/[^"]*)"/g)].map((m) => m[1]), [], 'root-relative URLs in index.html');
});

for (const backend of BACKENDS) {
  describe(`site on ${backend.name}`, () => {
    let browser;
    const t = (timings[backend.name] = {});

    before(async () => {
      browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: backend.flags });
    });

    after(async () => {
      await browser?.close();
    });

    /** A fresh profile at `viewport`, its page, and what its console and network said. */
    async function freshPage(viewport) {
      const context = await browser.newContext({ viewport });
      const page = await context.newPage();
      const messages = [];
      page.on('console', (m) => { if (m.type() === 'error' || m.type() === 'warning') messages.push(`${m.type()}: ${m.text()}`); });
      page.on('pageerror', (e) => messages.push(`page error: ${e.message}`));
      page.on('response', (r) => { if (r.status() >= 400) messages.push(`HTTP ${r.status()}: ${r.url()}`); });
      page.on('requestfailed', (r) => messages.push(`request failed: ${r.url()}`));
      return { context, page, messages };
    }

    test(`a normal load under ${SITE_BASE} logs no error or warning`, async () => {
      const { context, page, messages } = await freshPage({ width: 1280, height: 800 });
      try {
        await openApp(page, site.url);
        assert.equal(await page.evaluate(() => window.__comet.backend), backend.name);
        await page.waitForFunction(() => window.__comet.referenceState !== 'loading', null, { timeout: 30_000, polling: 100 });
        assert.equal(await page.evaluate(() => window.__comet.referenceState), 'ready');
        // A click and a few seconds of walking, as a visitor would start.
        const box = await page.locator('#view-gpu').boundingBox();
        await page.mouse.click(box.x + box.width * 0.68, box.y + box.height * 0.7);
        await page.evaluate(() => window.__comet.stepFrames(30));
        await page.waitForTimeout(500);
        const unexplained = messages.filter((m) => !SWIFTSHADER_MESSAGES.some((re) => re.test(m)));
        t.consoleMessages = messages.length;
        t.consoleSwiftShaderMessages = messages.length - unexplained.length;
        assert.deepEqual(unexplained, [], `the console on a normal load:\n${unexplained.join('\n')}`);
      } finally {
        await context.close();
      }
    });

    test('the readout shows the simulation speed and the real-time ratio', async () => {
      const { context, page } = await freshPage({ width: 1280, height: 800 });
      try {
        await openApp(page, site.url);
        await page.evaluate(() => window.__comet.setPlaying(true));
        await page.mouse.click(...(await (async () => { const b = await page.locator('#view-gpu').boundingBox(); return [b.x + b.width * 0.3, b.y + b.height * 0.75]; })()));
        await page.waitForTimeout(RUN_MS);
        // The readout refreshes a few times a second; wait for one after the meter's window filled.
        await page.waitForFunction(() => document.getElementById('readout').dataset.realTimeRatio, null, { timeout: 10_000, polling: 100 });
        const shown = await page.evaluate(() => ({
          text: document.getElementById('readout').textContent,
          ratio: Number(document.getElementById('readout').dataset.realTimeRatio),
          slowMotion: document.getElementById('slow-motion').hidden ? null : document.getElementById('slow-motion').textContent,
          speed: window.__comet.speed(),
        }));
        const match = shown.text.match(/simulation: ([\d.]+) of 30 frames per second, ([\d.]+)× real time/);
        assert.ok(match, `the readout says how fast the simulation runs: ${shown.text}`);
        assert.ok(Math.abs(Number(match[2]) - shown.ratio) < 0.006, `${match[2]} on the page, ${shown.ratio} in its data`);
        assert.ok(shown.ratio > 0 && shown.ratio <= 1.05, `a real-time ratio of ${shown.ratio}`);
        // Below 0.9× real time the page says the character moves in slow motion, and only then.
        assert.equal(shown.slowMotion !== null, shown.ratio < 0.9, `slow-motion note: ${shown.slowMotion}`);
        assert.doesNotMatch(shown.text, /≈ 0\.000/);
        t.simFps = Number(match[1]);
        t.realTimeRatio = shown.ratio;
        t.slowMotionShown = shown.slowMotion !== null;
        t.readout = shown.text;
        // The readout's lines stay inside their box at a laptop's width (nothing cut off at the right).
        const fits = await page.evaluate(() => { const r = document.getElementById('readout'); return r.scrollWidth <= r.clientWidth; });
        assert.ok(fits, 'the readout fits its box');
        await page.screenshot({ path: join(artifacts, `site-${backend.name}-running.png`) });
      } finally {
        await context.close();
      }
    });

    for (const viewport of VIEWPORTS) {
      test(`after a BVH upload at ${viewport.width}×${viewport.height} the side panel stays within the window`, async () => {
        const { context, page } = await freshPage({ width: viewport.width, height: viewport.height });
        try {
          await openApp(page, site.url);
          if (viewport.name === 'phone') {
            // The panels start closed on a phone; the style panel opens with a tap on its title.
            assert.equal(await page.evaluate(() => [...document.querySelectorAll('aside details')].some((d) => d.open)), false);
            await page.locator('aside summary', { hasText: 'Style capture' }).click();
          }
          await page.setInputFiles('#file', { name: 'walk.bvh', mimeType: 'text/plain', buffer: Buffer.from(mixamoBvh(300)) });
          await page.waitForFunction(() => !document.getElementById('trim').hidden, null, { timeout: 20_000, polling: 100 });
          await page.locator('#fit').scrollIntoViewIfNeeded();
          await page.screenshot({ path: join(artifacts, `site-${backend.name}-${viewport.name}-bvh.png`) });
          const layout = await page.evaluate(() => {
            const rect = (id) => { const r = document.querySelector(id).getBoundingClientRect(); return { left: r.left, right: r.right, top: r.top, bottom: r.bottom }; };
            return {
              aside: rect('aside'), fit: rect('#fit'), clipInfo: rect('#clip-info'),
              pageWidth: document.documentElement.scrollWidth, innerWidth: window.innerWidth, innerHeight: window.innerHeight,
            };
          });
          const { aside, fit, clipInfo } = layout;
          assert.ok(layout.pageWidth <= layout.innerWidth, `the page is ${layout.pageWidth} px wide in a ${layout.innerWidth}-px window`);
          assert.ok(aside.left >= 0 && aside.right <= layout.innerWidth, `side panel x ${aside.left}–${aside.right}`);
          assert.ok(clipInfo.left >= aside.left && clipInfo.right <= aside.right, `the clip's report x ${clipInfo.left}–${clipInfo.right}`);
          if (viewport.name === 'laptop') {
            // On a laptop the panel is one column of the screen, scrolling on its own.
            assert.ok(aside.top >= 0 && aside.bottom <= layout.innerHeight, `side panel y ${aside.top}–${aside.bottom} in a ${layout.innerHeight}-px window`);
          }
          // "Fit style and walk" is on screen, and inside the panel.
          assert.ok(fit.top >= 0 && fit.bottom <= layout.innerHeight && fit.left >= aside.left && fit.right <= aside.right,
            `"Fit style and walk" at x ${fit.left}–${fit.right}, y ${fit.top}–${fit.bottom}`);
          t[`${viewport.name}Layout`] = { asideRight: Math.round(aside.right), asideBottom: Math.round(aside.bottom), fitTop: Math.round(fit.top) };
          // The trim can be cancelled: the clip closes and the library is unchanged.
          const stylesBefore = await page.evaluate(() => window.__comet.styles());
          await page.click('#trim-cancel');
          assert.equal(await page.isHidden('#trim'), true);
          assert.match(await page.textContent('#status'), /cancelled/);
          assert.deepEqual(await page.evaluate(() => window.__comet.styles()), stylesBefore);
        } finally {
          await context.close();
        }
      });
    }

    test('a tap sets a goal and two fingers orbit the view', async () => {
      const context = await browser.newContext({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true });
      try {
        const page = await context.newPage();
        await openApp(page, site.url);
        const box = await page.locator('#view-gpu').boundingBox();
        await page.touchscreen.tap(box.x + box.width * 0.68, box.y + box.height * 0.7);
        assert.ok(await page.evaluate(() => window.__comet.lastTarget()), 'the tap hit the floor');
        const forward = () => page.evaluate(() => window.__comet.forwardOnFloor());
        const before = await forward();
        // Two fingers dragged sideways together turn the camera.
        const session = await context.newCDPSession(page);
        const at = (dx) => [
          { x: box.x + box.width * 0.4 + dx, y: box.y + box.height * 0.5, id: 1 },
          { x: box.x + box.width * 0.6 + dx, y: box.y + box.height * 0.5, id: 2 },
        ];
        await session.send('Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: at(0) });
        for (let dx = 10; dx <= 80; dx += 10) await session.send('Input.dispatchTouchEvent', { type: 'touchMove', touchPoints: at(dx) });
        await session.send('Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] });
        const after = await forward();
        const turnedRad = Math.abs(Math.atan2(before[0] * after[1] - before[1] * after[0], before[0] * after[0] + before[1] * after[1]));
        assert.ok(turnedRad > 0.2, `two fingers turned the camera by ${turnedRad.toFixed(3)} rad`);
      } finally {
        await context.close();
      }
    });

    test('the same pose looks the same on both backends', async () => {
      const { context, page } = await freshPage({ width: 1280, height: 800 });
      try {
        await openApp(page, site.url);
        await page.waitForFunction(() => window.__comet.referenceState !== 'loading', null, { timeout: 30_000, polling: 100 });
        await page.evaluate(() => window.__comet.reset());
        await page.evaluate((n) => window.__comet.stepFrames(n), POSE_FRAMES);
        const shot = await page.evaluate(() => window.__comet.capturePose());
        assert.ok(shot && shot.width > 20 && shot.height > 40, `the character's box: ${JSON.stringify(shot && { ...shot, rgbaBase64: undefined })}`);
        const rgba = Buffer.from(shot.rgbaBase64, 'base64');
        poses[backend.name] = { ...shot, rgba };
        t.poseBox = { x: shot.x, y: shot.y, width: shot.width, height: shot.height };
        t.poseMeanRgb = meanRgb(rgba);
        const first = poses[BACKENDS[0].name];
        if (backend.name !== BACKENDS[0].name && first) {
          assert.deepEqual([shot.x, shot.y, shot.width, shot.height], [first.x, first.y, first.width, first.height], 'the same box on both');
          let sum = 0, n = 0;
          for (let i = 0; i < rgba.length; i += 4) for (let c = 0; c < 3; c++) { sum += Math.abs(rgba[i + c] - first.rgba[i + c]); n++; }
          const meanAbs = sum / n / 255;
          timings.poseMeanAbsDiff = Number(meanAbs.toFixed(4));
          assert.ok(meanAbs < MAX_MEAN_ABS_DIFF, `mean absolute difference ${(meanAbs * 100).toFixed(2)} % (WebGPU ${first.rgba.length / 4} px mean ${meanRgb(first.rgba)}, ${backend.name} ${meanRgb(rgba)})`);
        }
      } finally {
        await context.close();
      }
    });
  });
}

/** The mean colour of RGBA pixels, rounded. */
function meanRgb(rgba) {
  const sum = [0, 0, 0];
  for (let i = 0; i < rgba.length; i += 4) for (let c = 0; c < 3; c++) sum[c] += rgba[i + c];
  return sum.map((v) => Math.round(v / (rgba.length / 4)));
}

