// The test hook `window.__comet`: what the browser tests read and drive (simulated time goes through here,
// never the clock). Its shape is the tests' contract (e2e/app.test.mjs, e2e/site.test.mjs).
import { canonicalJointNames, clipFromBvh, coreBuild, hasGpuRenderer } from './core';
import type { Session } from './app/session';
import type { CharacterView } from './ui/view';
import { byId } from './ui/dom';

declare global {
  interface Window { __comet?: unknown }
}

/** The seed `reset` restarts with (the one the page starts with). */
const RESET_SEED = '1';
/** Repetitions of the RGF search behind `benchmark`'s and `timings`' RGF cost. */
const BENCHMARK_RGF_REPS = 50;
const TIMINGS_RGF_REPS = 20;
const P95 = 0.95;
const XYZ = 3;
/** The character's box in `capturePose` is the joints' projected box grown by this share of its size on each
 * side, and at least this many pixels (the mesh reaches beyond the joints: the head, the hands, the feet). */
const BOX_MARGIN_SHARE = 0.15;
const BOX_MARGIN_PX = 12;
const RGBA = 4;

export interface HookedPage {
  session: Session;
  view: CharacterView;
  setPaused(paused: boolean): void;
  /** Back to the start keyframe with the seed slider's seed. */
  restart(): void;
  /** Draws the current frame. */
  draw(): void;
  /** Turns the frame loop's drawing on or off (the simulation goes on). */
  setDrawing(on: boolean): void;
}

/** `readyMs`: when the page became interactive, ms since navigation start; `startup`: the times of its stages. */
export function installTestHook(page: HookedPage, readyMs: number, startup: Record<string, number>) {
  const { session, view } = page;
  const studio = session.studio;
  const pelvis = () => Array.from(studio.positions().subarray(0, XYZ));
  window.__comet = {
    startup,
    /** Steps `n` frames one by one; the median and 95th percentile of the core's own per-step time, ms. */
    benchmark: (n: number) => {
      const ms: number[] = [];
      for (let i = 0; i < n; i++) { studio.step(1); ms.push(studio.lastStepMs); }
      ms.sort((a, b) => a - b);
      return { medianMs: ms[Math.floor(n / 2)], p95Ms: ms[Math.floor(n * P95)], rgfSearchMs: studio.rgfCostMs(BENCHMARK_RGF_REPS) };
    },
    ready: true,
    tti: readyMs,
    gpuBuild: hasGpuRenderer(),
    coreBuild,
    get backend() { return view.backend; },
    get referenceState() { return session.referenceState; },
    pause: () => page.setPaused(true),
    /** The frame loop's drawing off or on: measures what the rest of the page costs the main thread where a
     * software-rendered frame alone takes longer than a long task. */
    setDrawing: (on: boolean) => page.setDrawing(on),
    /** Back to the standing start with seed 1, no goals, camera on the character (deterministic tests). */
    reset: () => { page.setPaused(true); byId<HTMLInputElement>('seed').value = RESET_SEED; page.restart(); page.draw(); },
    stepFrames: (n: number) => { session.advance(n); page.draw(); return pelvis(); },
    pelvis,
    /** World position (metres, Z-up) of a canonical joint as shown, e.g. `right_wrist`. */
    joint: (name: string) => {
      const j = canonicalJointNames().indexOf(name);
      if (j < 0) throw new Error(`no joint ${name}`);
      return Array.from(studio.positions().subarray(j * XYZ, j * XYZ + XYZ));
    },
    forwardOnFloor: () => view.forwardOnFloor(),
    /** Where a world point (metres, Z-up) is drawn, in the page's CSS pixels as `page.mouse` takes them; null
     * behind the camera. */
    clientPixelOf: (xyz: [number, number, number]) => {
      const px = view.pixelOf(xyz);
      if (!px) return null;
      const canvas = view.canvas, r = canvas.getBoundingClientRect();
      return [r.left + (px[0] * r.width) / canvas.width, r.top + (px[1] * r.height) / canvas.height];
    },
    /** The canonical joints' names, in the order of `positions` and `walkFrames`. */
    jointNames: () => canonicalJointNames(),
    /** The goals pursued now and queued: `[slot, x, y, z, active]` per goal (`Studio.goalMarkers`). */
    goals: () => Array.from(studio.goalMarkers()),
    frame: () => studio.frame,
    /** Shown frames kept for scrubbing and export, the start pose included (under a style's cadence the model's
     * `frame` runs ahead of or behind them). */
    historyLength: () => studio.historyLength,
    lastTarget: () => session.lastTarget,
    hasCharacter: () => view.gpu?.hasCharacter ?? null,
    diagnostics: () => Array.from(studio.diagnostics()),
    /** The onset guidance weights in use, [path, pose] (`Studio.onsetGuidance`). */
    onsetGuidance: () => Array.from(studio.onsetGuidance()),
    /** The intention gain in use (`Studio.intentionGain`). */
    intentionGain: () => studio.intentionGain(),
    /** The feedback's α toward a captured style (`Studio.styleAlpha`). */
    styleAlpha: () => studio.styleAlpha(),
    styles: () => Array.from(document.querySelectorAll('#styles li')).map((li) => (li as HTMLElement).dataset.name),
    activeStyle: () => session.activeStyle,
    /** Model frames per shown frame: 1, or with a style the rate that plays the walk at its clip's cadence. */
    playbackRate: () => studio.playbackRate,
    timings: () => ({ stepMs: session.stepEmaMs, rgfMs: studio.rgfCostMs(TIMINGS_RGF_REPS), renderMs: view.renderEmaMs }),
    /** The live loop's speed: simulated frames per wall second and the real-time ratio (NaN while it measures). */
    speed: () => ({ simFps: session.speed.simFps(), realTimeRatio: session.speed.realTimeRatio() }),
    /** Plays (true) or pauses the live loop, which then runs on the page's own clock. */
    setPlaying: (playing: boolean) => page.setPaused(!playing),
    /** Draws the current pose with the camera snapped onto the character (no trail, so the image depends on the
     * pose alone) and returns the pixels of the character's box on the GPU canvas, RGBA, base64. */
    capturePose: () => {
      const gpu = view.gpu;
      if (!gpu) return null;
      view.clearTrail();
      page.draw();
      const canvas = view.canvas;
      const px = gpu.project(studio.positions());
      let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
      for (let i = 0; i + 1 < px.length; i += 2) {
        if (!Number.isFinite(px[i]) || !Number.isFinite(px[i + 1])) continue;
        x0 = Math.min(x0, px[i]); x1 = Math.max(x1, px[i]); y0 = Math.min(y0, px[i + 1]); y1 = Math.max(y1, px[i + 1]);
      }
      const mx = Math.max(BOX_MARGIN_PX, (x1 - x0) * BOX_MARGIN_SHARE), my = Math.max(BOX_MARGIN_PX, (y1 - y0) * BOX_MARGIN_SHARE);
      const box = {
        x: Math.max(0, Math.floor(x0 - mx)), y: Math.max(0, Math.floor(y0 - my)),
        right: Math.min(canvas.width, Math.ceil(x1 + mx)), bottom: Math.min(canvas.height, Math.ceil(y1 + my)),
      };
      const copy = document.createElement('canvas');
      copy.width = canvas.width;
      copy.height = canvas.height;
      const ctx = copy.getContext('2d', { willReadFrequently: true })!;
      // In the same task as the draw: a WebGPU or WebGL canvas keeps its pixels only until the frame is shown.
      ctx.drawImage(canvas, 0, 0);
      const w = box.right - box.x, h = box.bottom - box.y;
      const data = ctx.getImageData(box.x, box.y, w, h).data;
      let binary = '';
      for (let i = 0; i < w * h * RGBA; i++) binary += String.fromCharCode(data[i]);
      return { x: box.x, y: box.y, width: w, height: h, rgbaBase64: btoa(binary) };
    },
    /** Steps `n` frames without drawing each; returns every shown pose (n × 22 × xyz), then draws once. */
    walkFrames: (n: number) => {
      const out: number[] = [];
      for (let i = 0; i < n; i++) { session.advance(1); out.push(...studio.positions()); }
      page.draw();
      return out;
    },
    /** Joint positions of the shown pose (22 × xyz, metres, Z-up). */
    positions: () => Array.from(studio.positions()),
    /** A BVH's canonical joint positions, every frame (frames × 22 × xyz), through the core's importer. */
    bvhPositions: (text: string) => { const c = clipFromBvh(new TextEncoder().encode(text)); const p = Array.from(c.positions()); c.free(); return p; },
    /** Re-imports a BVH through the core; returns its frame count (throws on a bad file). */
    bvhFrames: (text: string) => { const c = clipFromBvh(new TextEncoder().encode(text)); const n = c.frameCount; c.free(); return n; },
  };
}

/** The hook of a page that could not start: the tests read `ready` and `error`. */
export function installFailedHook(error: string) {
  window.__comet = { ready: false, error };
}
