// What the browser tests share: the two Chromium set-ups (WebGPU, WebGL2 only), the static site built once per
// test file and served under a deep subpath by the plain static server (scripts/serve-site.mjs), and opening
// the app there.
import assert from 'node:assert/strict';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { build } from 'vite';
import { serveSite } from '../scripts/serve-site.mjs';

export const root = join(dirname(fileURLToPath(import.meta.url)), '..');
export const artifacts = join(root, 'e2e', 'artifacts');
export const chromiumPath = process.env.CHROMIUM_PATH || '/usr/bin/chromium';
/** The site is served here, as on a project page or a CDN folder: nothing may assume it sits at the root. */
export const SITE_BASE = '/some/deep/path/';

const BASE_FLAGS = [
  '--no-sandbox', '--no-first-run', '--disable-background-networking', '--disable-component-update',
  '--disable-sync', '--disable-quic', '--enable-unsafe-swiftshader',
];
// A WebGPU adapter needs the unsafe flag; presenting to a WebGPU canvas on SwiftShader needs the Vulkan ones.
const WEBGPU_FLAGS = ['--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=swiftshader', '--use-angle=swiftshader'];
export const BACKENDS = [
  { name: 'WebGPU', flags: [...BASE_FLAGS, ...WEBGPU_FLAGS] },
  { name: 'WebGL2', flags: BASE_FLAGS },
];

/** Builds web/dist (`vite build`, as `npm run build` does after the WASM build) and serves it at SITE_BASE;
 * resolves to `{ url, close }`. */
export async function buildSite() {
  await build({ root: join(root, 'web'), logLevel: 'warn', build: { outDir: 'dist', emptyOutDir: true } });
  return serveSite({ dir: join(root, 'web', 'dist'), base: SITE_BASE });
}

/** Opens the app at `url`, waits until it is wired, and pauses it (simulated time then goes through the hook). */
export async function openApp(page, url) {
  await page.goto(url);
  await page.waitForFunction(() => window.__comet && 'ready' in window.__comet, null, { timeout: 60_000, polling: 100 });
  const ready = await page.evaluate(() => window.__comet.ready);
  assert.equal(ready, true, `the app did not start: ${await page.textContent('#status')}`);
  await page.evaluate(() => window.__comet.pause());
}
