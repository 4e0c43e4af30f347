// Style capture in the browser (WebGL2 only: the style panel does not depend on the view): a 5-min upload and
// fit run in the style worker while a long-task observer watches the main thread, and two different style clips
// each move the walk's trunk lean toward their own clip.
import { test, describe, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, writeFileSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { build, preview } from 'vite';
import { mixamoBvh } from './bvh-fixture.mjs';

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const artifacts = join(root, 'e2e', 'artifacts');
const chromiumPath = process.env.CHROMIUM_PATH || '/usr/bin/chromium';
const FLAGS = ['--no-sandbox', '--no-first-run', '--disable-background-networking', '--disable-component-update',
  '--disable-sync', '--disable-quic', '--enable-unsafe-swiftshader'];
/** 5 minutes at 30 fps. */
const LONG_FRAMES = 9000;
/** Frames walked in each style. */
const WALK_FRAMES = 240;

let server, baseUrl, browser, page;
const timings = {};

before(async () => {
  mkdirSync(artifacts, { recursive: true });
  await build({ root: join(root, 'web'), logLevel: 'warn', build: { outDir: 'dist', emptyOutDir: true } });
  server = await preview({ root: join(root, 'web'), logLevel: 'warn', preview: { host: '127.0.0.1', port: 0, strictPort: false } });
  baseUrl = `http://127.0.0.1:${server.httpServer.address().port}/`;
  browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: FLAGS });
  page = await (await browser.newContext({ viewport: { width: 1400, height: 1000 } })).newPage();
  // A loaded 2-core machine with a software GPU: navigations may take longer than the default 30 s.
  page.setDefaultNavigationTimeout(120_000);
  page.on('pageerror', (e) => console.log(`[style] page error: ${e.message}`));
});

after(async () => {
  await browser?.close();
  await server?.close();
  writeFileSync(join(artifacts, 'style-timings.json'), JSON.stringify(timings, null, 2));
  console.log('[e2e style] timings', JSON.stringify(timings));
});

async function openApp() {
  await page.goto(baseUrl);
  await page.waitForFunction(() => window.__comet && 'ready' in window.__comet, null, { timeout: 60_000, polling: 100 });
  assert.equal(await page.evaluate(() => window.__comet.ready), true, await page.textContent('#status'));
  await page.evaluate(() => window.__comet.pause());
  await page.waitForFunction(() => window.__comet.referenceState !== 'loading', null, { timeout: 60_000, polling: 100 });
}

/** Uploads a BVH, fits it under `name` and waits until the library lists it as the active style. The file is
 * handed over from disk: a buffer is decoded inside the page by the test driver, one main-thread task of its
 * own (800 ms for the 5-min clip). */
async function fitStyle(name, text, timeoutMs) {
  const file = join(artifacts, `${name}.bvh`);
  writeFileSync(file, text);
  await page.setInputFiles('#file', file);
  await page.waitForFunction(() => !document.getElementById('trim').hidden, null, { timeout: timeoutMs, polling: 100 });
  await page.fill('#style-name', name);
  await page.click('#fit');
  await page.waitForFunction((n) => window.__comet.activeStyle() === n && window.__comet.styles().includes(n), name, { timeout: timeoutMs, polling: 100 });
}

/** Mean trunk lean (degrees; neck over pelvis, forward from the hips) of frames × 22 × xyz positions. */
function trunkLeanDeg(positions) {
  const n = positions.length / 66;
  let sum = 0;
  for (let f = 0; f < n; f++) {
    const p = (j, k) => positions[f * 66 + j * 3 + k];
    // forward = (left hip − right hip) × up
    const ax = p(1, 0) - p(2, 0), ay = p(1, 1) - p(2, 1);
    const len = Math.hypot(ax, ay) || 1;
    const fx = ay / len, fy = -ax / len;
    const tx = p(12, 0) - p(0, 0), ty = p(12, 1) - p(0, 1), tz = p(12, 2) - p(0, 2);
    sum += Math.atan2(tx * fx + ty * fy, tz) * 180 / Math.PI;
  }
  return sum / n;
}

/** Walks `WALK_FRAMES` from the start toward a floor click; returns every shown pose. */
async function walk() {
  const box = await page.locator('#stage canvas[aria-label]:not([hidden])').boundingBox();
  await page.evaluate(() => window.__comet.reset());
  await page.mouse.click(box.x + box.width * 0.68, box.y + box.height * 0.7);
  return page.evaluate((frames) => window.__comet.walkFrames(frames), WALK_FRAMES);
}

describe('style capture', () => {
  test('a 5-min clip is opened and fitted off the main thread', async () => {
    await openApp();
    await page.evaluate(() => {
      window.__longTasks = [];
      new PerformanceObserver((list) => {
        for (const e of list.getEntries()) window.__longTasks.push([Math.round(e.startTime), Math.round(e.duration)]);
      }).observe({ type: 'longtask' });
    });
    // The idle page first (paused: once settled, it draws nothing).
    const idleFrom = await page.evaluate(() => performance.now() + 1500);
    await page.waitForTimeout(5000);
    // Here one software-rendered frame of the clip preview takes 200-300 ms by itself, so the upload and fit
    // are measured with the frame loop's drawing off: what they cost the main thread.
    await page.evaluate(() => window.__comet.setDrawing(false));
    const uploadFrom = await page.evaluate(() => performance.now());
    const started = Date.now();
    await fitStyle('five-minutes', mixamoBvh(LONG_FRAMES), 240_000);
    timings.longUploadAndFitWallMs = Date.now() - started;
    const uploadTo = await page.evaluate(() => performance.now());
    await page.evaluate(() => window.__comet.setDrawing(true));
    const tasks = await page.evaluate(() => window.__longTasks);
    const idle = tasks.filter(([t]) => t >= idleFrom && t < uploadFrom).map(([, d]) => d);
    const during = tasks.filter(([t]) => t >= uploadFrom && t < uploadTo).map(([, d]) => d);
    timings.idleLongTasks = { count: idle.length, maxMs: idle.length ? Math.max(...idle) : 0 };
    timings.uploadAndFitLongTasks = { count: during.length, maxMs: during.length ? Math.max(...during) : 0, all: tasks };
    assert.ok(timings.idleLongTasks.maxMs <= 100, `the idle paused page: ${JSON.stringify(timings.idleLongTasks)}`);
    assert.ok(timings.uploadAndFitLongTasks.maxMs <= 100,
      `no main-thread task over 100 ms during the 5-min upload and fit: ${JSON.stringify(timings.uploadAndFitLongTasks)}`);
    timings.longFitExplainer = await page.textContent('#style-explainer');
    const item = await page.textContent('#styles li[data-name="five-minutes"]');
    assert.match(item, /K \d+ kept, log-lik/, item);
    assert.ok(timings.longFitExplainer.length > 10, 'the explainer says what the fit changed');
    assert.equal(await page.isHidden('#style-side'), false, 'the side-by-side preview shows');
  });

  test('two style clips each move the trunk lean toward their own clip', async () => {
    await page.click('#default-style');
    const unstyled = trunkLeanDeg(await walk());
    assert.equal(await page.evaluate(() => window.__comet.playbackRate()), 1, 'the default walk plays at the model\'s own pace');
    const clips = { forward: mixamoBvh(300, { spineX: 30 }), back: mixamoBvh(300, { spineX: -30 }) };
    const result = { unstyled };
    for (const [name, text] of Object.entries(clips)) {
      const clipLean = trunkLeanDeg(await page.evaluate((t) => window.__comet.bvhPositions(t), text));
      await fitStyle(name, text, 60_000);
      assert.match(await page.textContent('#style-explainer'), /steps\/s/, 'the explainer gives the clip\'s cadence');
      const styled = trunkLeanDeg(await walk());
      // The walk plays at the clip's cadence: the rate has left 1 and stays within its bounds.
      const playbackRate = await page.evaluate(() => window.__comet.playbackRate());
      assert.ok(Math.abs(playbackRate - 1) > 1e-3 && playbackRate >= 0.6 && playbackRate <= 1.6, `style "${name}": rate ${playbackRate}`);
      result[name] = { clipLean, styled, playbackRate };
      assert.ok(Math.abs(styled - clipLean) < Math.abs(unstyled - clipLean),
        `style "${name}": trunk lean ${styled.toFixed(1)}° is no closer to the clip's ${clipLean.toFixed(1)}° than the unstyled ${unstyled.toFixed(1)}°`);
    }
    assert.ok(Math.abs(result.forward.clipLean - result.back.clipLean) > 10, `the two clips differ: ${JSON.stringify(result)}`);
    timings.trunkLean = result;
  });

  test('the active style survives a reload', async () => {
    await openApp();
    await page.waitForFunction(() => window.__comet.activeStyle() === 'back', null, { timeout: 60_000, polling: 100 });
    const item = await page.textContent('#styles li.active');
    assert.match(item, /^back /, item);
  });
});
