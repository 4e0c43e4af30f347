// The page's side of the style-fitting worker (../style-worker.ts): opening a BVH and fitting a style there,
// with progress, and what comes back (a canonical clip as bytes, a style mixture as bytes, the fit report).
import { clipFromBytes, type MotionClip } from '../core';
import type { StyleReply, StyleRequest } from '../style-worker';

/** The walking reference the worker adapts (the page's own copy, app/assets.ts). */
const WALK_URL = '/models/rgf-walk-gmm.json';

/** What the core reports after fitting a style (the subset the page shows). */
export interface StyleFitReport {
  method_used: 'adapt' | 'diagonal' | 'short-clip';
  fallback: string | null;
  frames: number;
  components_kept: number;
  effective_components: number;
  log_likelihood: number;
  /** The clip's cadence while it walks (none for a clip that does not walk): the walk is played at it. */
  steps_per_s: number | null;
  explainer: string;
}

/** `positions`: the fitted segment's joint positions (frames × 22 × 3), for the side-by-side preview. */
export interface FittedStyle { mixture: Uint8Array; report: StyleFitReport; bvh: string | null; positions: Float32Array; frames: number; ms: number }

export type Progress = (stage: string, fraction: number) => void;

type Pending = { resolve: (r: StyleReply) => void; reject: (e: Error) => void; progress: Progress };

type Body<R> = R extends unknown ? Omit<R, 'id'> : never;

export class StyleFitting {
  private readonly worker = new Worker(new URL('../style-worker.ts', import.meta.url), { type: 'module' });
  private readonly pending = new Map<number, Pending>();
  private nextId = 1;

  constructor() {
    this.worker.onmessage = (e: MessageEvent<StyleReply>) => {
      const r = e.data;
      const p = this.pending.get(r.id);
      if (!p) return;
      if (r.kind === 'progress') { p.progress(r.stage, r.fraction); return; }
      this.pending.delete(r.id);
      if (r.kind === 'error') p.reject(new Error(r.message));
      else p.resolve(r);
    };
    this.worker.onerror = (e) => {
      for (const p of this.pending.values()) p.reject(new Error(`style worker: ${e.message || 'failed to start'}`));
      this.pending.clear();
    };
  }

  private request(body: Body<StyleRequest>, transfer: Transferable[], progress: Progress): Promise<StyleReply> {
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject, progress });
      this.worker.postMessage({ ...body, id } as StyleRequest, transfer);
    });
  }

  /** Parses and retargets a BVH file in the worker; the clip comes back on the canonical rig at 30 fps. */
  async open(bvh: Uint8Array, progress: Progress): Promise<MotionClip> {
    const buffer = bvh.slice().buffer;
    const r = await this.request({ kind: 'open', bvh: buffer }, [buffer], progress);
    if (r.kind !== 'opened') throw new Error('style worker: unexpected reply');
    return clipFromBytes(new Uint8Array(r.clip), r.info);
  }

  /** Fits frames [start, end) of a clip; `wantBvh` also returns the segment as canonical BVH (to save it). */
  async fit(clip: MotionClip, start: number, end: number, k: number, seed: bigint, wantBvh: boolean, progress: Progress): Promise<FittedStyle> {
    const buffer = clip.toBytes().slice().buffer;
    const r = await this.request({ kind: 'fit', clip: buffer, info: clip.info(), start, end, k, seed, walkUrl: WALK_URL, wantBvh }, [buffer], progress);
    return fitted(r);
  }

  /** Fits a saved segment (canonical BVH text). */
  async fitBvh(bvh: string, k: number, seed: bigint, progress: Progress): Promise<FittedStyle> {
    const buffer = new TextEncoder().encode(bvh).buffer as ArrayBuffer;
    const r = await this.request({ kind: 'fit-bvh', bvh: buffer, k, seed, walkUrl: WALK_URL }, [buffer], progress);
    return fitted(r);
  }
}

function fitted(r: StyleReply): FittedStyle {
  if (r.kind !== 'fitted') throw new Error('style worker: unexpected reply');
  return { mixture: new Uint8Array(r.mixture), report: JSON.parse(r.report) as StyleFitReport, bvh: r.bvh, positions: r.positions, frames: r.frames, ms: r.ms };
}
