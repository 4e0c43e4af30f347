// The test hook `window.__comet`: what the browser tests read and drive (simulated time goes through here,
// never the clock). Its shape is the tests' contract (e2e/app.test.mjs).
import { clipFromBvh, coreBuild, hasGpuRenderer } from './core';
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

export interface HookedPage {
  session: Session;
  view: CharacterView;
  setPaused(paused: boolean): void;
  /** Back to the start keyframe with the seed slider's seed. */
  restart(): void;
  /** Draws the current frame. */
  draw(): void;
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
    /** Back to the standing start with seed 1, no goals, camera on the character (deterministic tests). */
    reset: () => { page.setPaused(true); byId<HTMLInputElement>('seed').value = RESET_SEED; page.restart(); page.draw(); },
    stepFrames: (n: number) => { session.advance(n); page.draw(); return pelvis(); },
    pelvis,
    frame: () => studio.frame,
    lastTarget: () => session.lastTarget,
    hasCharacter: () => view.gpu?.hasCharacter ?? null,
    diagnostics: () => Array.from(studio.diagnostics()),
    styles: () => Array.from(document.querySelectorAll('#styles li')).map((li) => (li as HTMLElement).dataset.name),
    activeStyle: () => session.activeStyle,
    timings: () => ({ stepMs: session.stepEmaMs, rgfMs: studio.rgfCostMs(TIMINGS_RGF_REPS), renderMs: view.renderEmaMs }),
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
