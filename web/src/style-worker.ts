// The style-fitting worker: opening an uploaded BVH (parse, retarget, resample) and fitting a style (MAP
// adaptation of the walk mixture) run here, off the page's main thread, so a long clip never freezes it. It is
// the second place the WASM core is loaded (its own realm; core.ts is the page's). Protocol: StyleRequest in,
// StyleReply out (ui/style-fitting.ts is the other side).
import init, { MotionClip, StyleFitter, installPanicHook } from '../pkg/comet.js';
import { hasRelaxedSimd } from './relaxed-simd.js';

export type StyleRequest =
  | { id: number; kind: 'open'; bvh: ArrayBuffer }
  | { id: number; kind: 'fit'; clip: ArrayBuffer; info: string; start: number; end: number; k: number; seed: bigint; walkUrl: string; wantBvh: boolean }
  | { id: number; kind: 'fit-bvh'; bvh: ArrayBuffer; k: number; seed: bigint; walkUrl: string };

export type StyleReply =
  | { id: number; kind: 'progress'; stage: string; fraction: number }
  | { id: number; kind: 'opened'; clip: ArrayBuffer; info: string; frames: number }
  | { id: number; kind: 'fitted'; mixture: ArrayBuffer; report: string; bvh: string | null; positions: Float32Array; frames: number; ms: number }
  | { id: number; kind: 'error'; message: string };

let ready: Promise<void> | null = null;
let fitter: Promise<StyleFitter> | null = null;

function loadCore(): Promise<void> {
  const module_or_path = hasRelaxedSimd() ? new URL('../pkg/comet_relaxed_bg.wasm', import.meta.url) : undefined;
  ready ??= init({ module_or_path }).then(() => installPanicHook());
  return ready;
}

/** The fitter with the walk mixture, fetched once (the browser's cache usually has it from the page). */
function fitterFor(walkUrl: string): Promise<StyleFitter> {
  fitter ??= (async () => {
    await loadCore();
    let text: string | undefined;
    try {
      const response = await fetch(walkUrl);
      if (response.ok) text = await response.text();
    } catch {
      // No walk mixture: the fit falls back to the diagonal fit from scratch and its report says so.
    }
    return new StyleFitter(text);
  })();
  return fitter;
}

const post = (reply: StyleReply, transfer: Transferable[] = []) => (self as unknown as Worker).postMessage(reply, transfer);
const progress = (id: number, stage: string, fraction: number) => post({ id, kind: 'progress', stage, fraction });

/** Copies a wasm-bindgen `Uint8Array` into its own transferable buffer. */
function own(bytes: Uint8Array): ArrayBuffer {
  return bytes.slice().buffer;
}

async function fit(id: number, clip: MotionClip, start: number, end: number, k: number, seed: bigint, walkUrl: string, wantBvh: boolean) {
  progress(id, 'loading the walk mixture', 0.3);
  const f = await fitterFor(walkUrl);
  progress(id, `fitting ${end - start} frames`, 0.5);
  const t0 = performance.now();
  const mixture = f.fit(clip, start, end, k, seed);
  const ms = performance.now() - t0;
  progress(id, wantBvh ? 'saving the segment' : 'preparing the preview', 0.9);
  const segment = clip.slice(start, end);
  const bvh = wantBvh ? segment.toBvh() : null;
  const positions = segment.positions();
  segment.free();
  const buffer = own(mixture);
  post({ id, kind: 'fitted', mixture: buffer, report: f.lastReport, bvh, positions, frames: end - start, ms }, [buffer, positions.buffer]);
}

self.onmessage = async (event: MessageEvent<StyleRequest>) => {
  const r = event.data;
  let clip: MotionClip | null = null;
  try {
    progress(r.id, 'loading the core', 0.05);
    await loadCore();
    if (r.kind === 'open') {
      progress(r.id, 'reading and retargeting the BVH', 0.2);
      clip = MotionClip.fromBvh(new Uint8Array(r.bvh));
      const buffer = own(clip.toBytes());
      post({ id: r.id, kind: 'opened', clip: buffer, info: clip.info(), frames: clip.frameCount }, [buffer]);
    } else if (r.kind === 'fit') {
      clip = MotionClip.fromBytes(new Uint8Array(r.clip), r.info);
      await fit(r.id, clip, r.start, r.end, r.k, r.seed, r.walkUrl, r.wantBvh);
    } else {
      progress(r.id, 'reading the saved segment', 0.2);
      clip = MotionClip.fromBvh(new Uint8Array(r.bvh));
      await fit(r.id, clip, 0, clip.frameCount, r.k, r.seed, r.walkUrl, false);
    }
  } catch (e) {
    post({ id: r.id, kind: 'error', message: e instanceof Error ? e.message : String(e) });
  } finally {
    clip?.free();
  }
};
