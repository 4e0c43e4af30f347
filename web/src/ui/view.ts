// The character view: the wgpu view (WebGPU, else WebGL2) with its 2D overlay where the browser offers one,
// else the 2D canvas; it draws one frame of whatever the frame loop chose to show.
import { canonicalJointNames, type GpuView, type MotionClip, type Studio } from '../core';
import { byId, errorMessage, setStatus } from './dom';
import { drawOverlay } from './overlay';
import { SkeletonView } from './skeleton-view';
import { smoothMs } from '../app/clock';

/** What a frame shows: the live character, a frame of its history, or a frame of a clip being previewed. */
export type Shown =
  | { kind: 'live' }
  | { kind: 'history'; positions: Float32Array }
  /** `positions`: the clip frame's joint positions; `snap` moves the wgpu camera there at once, after which
   * the view calls `snapped`. */
  | { kind: 'clip'; clip: MotionClip; frame: number; positions: Float32Array; snap: boolean; snapped: () => void };

export class CharacterView {
  readonly view2d: SkeletonView;
  /** Smoothed time of drawing one frame, ms. */
  renderEmaMs = 0;

  constructor(readonly gpu: GpuView | null) {
    this.view2d = new SkeletonView(byId('view-2d'));
    this.view2d.setJoints(canonicalJointNames());
    if (gpu) {
      byId('view-gpu').hidden = false;
      byId('view-overlay').hidden = false;
      byId('view-2d').hidden = true;
    }
  }

  /** The API that draws: the wgpu view's (WebGPU or WebGL2) or '2D canvas'. */
  get backend(): string {
    return this.gpu?.backend ?? this.view2d.backend;
  }

  /** The canvas on screen, the one that takes clicks. */
  get canvas(): HTMLCanvasElement {
    return this.gpu ? byId('view-gpu') : byId('view-2d');
  }

  orbit(dxPx: number, dyPx: number, zoom: number) {
    if (this.gpu) this.gpu.orbit(dxPx, dyPx, zoom); else this.view2d.orbit(dxPx, dyPx, zoom);
  }

  /** The floor point (world xy, metres) under canvas pixel (xPx, yPx), or null above the horizon. */
  floorPoint(xPx: number, yPx: number): [number, number] | null {
    return this.gpu ? this.gpu.floorPoint(xPx, yPx) : this.view2d.floorPoint(xPx, yPx);
  }

  /** The canvas pixel where world point `p` (metres, Z-up) is drawn, or null behind the camera. */
  pixelOf(p: [number, number, number]): [number, number] | null {
    if (!this.gpu) return this.view2d.project(p);
    const [x, y] = this.gpu.project(new Float32Array(p));
    return Number.isFinite(x) && Number.isFinite(y) ? [x, y] : null;
  }

  /** The camera's forward direction on the floor, world xy. */
  forwardOnFloor(): [number, number] {
    return this.gpu ? this.gpu.forwardOnFloor() : this.view2d.forwardOnFloor();
  }

  /** After a simulation step: the 2D view keeps its own pelvis trail (the wgpu view reads the Studio's). */
  pushTrail(positions: Float32Array) {
    this.view2d.pushTrail(positions);
  }

  clearTrail() {
    this.view2d.clearTrail();
    this.gpu?.clearTrail();
  }

  /** Aims the 2D view's camera at the pelvis of `positions` at once. */
  snapTo(positions: Float32Array) {
    this.view2d.follow(positions, true);
  }

  draw(studio: Studio, shown: Shown, showIntention: boolean) {
    const startMs = performance.now();
    const live = shown.kind === 'live';
    if (this.gpu) {
      const gpu = this.gpu;
      try {
        if (shown.kind === 'clip') {
          gpu.drawClipFrame(shown.clip, shown.frame, shown.snap);
          shown.snapped();
        } else if (shown.kind === 'history') {
          gpu.drawPositions(shown.positions);
        } else {
          gpu.drawStudio(studio, false);
        }
      } catch (e) {
        setStatus(`Rendering failed: ${errorMessage(e)}`, true);
      }
      const finishing = live && studio.finishing ? { report: studio.finishingReport(), positions: studio.positions().slice() } : null;
      drawOverlay(byId('view-overlay'), { arrows: live && showIntention ? studio.intentionArrows() : null, finishing }, (p) => gpu.project(p));
    } else {
      const overlay = live ? { goals: studio.goalMarkers(), arrows: studio.intentionArrows(), showIntention } : null;
      // A view into the core's memory, taken after the calls above (which may move it) and read at once.
      const positions = shown.kind === 'live' ? studio.positions() : shown.positions;
      this.view2d.follow(positions);
      this.view2d.draw(positions, overlay);
    }
    this.renderEmaMs = smoothMs(this.renderEmaMs, performance.now() - startMs);
  }

  /** The view as one image (the GPU view with its overlay); call right after `draw`, in the same task. */
  composite(): HTMLCanvasElement {
    const canvas = this.canvas;
    const out = document.createElement('canvas');
    out.width = canvas.width;
    out.height = canvas.height;
    const ctx = out.getContext('2d')!;
    ctx.drawImage(canvas, 0, 0);
    if (this.gpu) ctx.drawImage(byId<HTMLCanvasElement>('view-overlay'), 0, 0);
    return out;
  }
}
