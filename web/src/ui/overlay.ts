// A transparent 2D canvas over the GPU view for the intention arrows (the GPU view draws goals and the skeleton
// itself, on WebGPU and WebGL2). The core projects every point.
import { ARROW_HEAD_HALF_ANGLE_RAD, ARROW_HEAD_PX, ARROW_LINE_PX, SLOT_COLOURS } from './skeleton-view';

/** Floats per arrow: token, from xyz, to xyz. */
const ARROW_FLOATS = 7;

export interface OverlayInput {
  /** `[token, from xyz, to xyz]` per active intention token, or null to hide the arrows. */
  arrows: Float32Array | null;
}

export function drawOverlay(canvas: HTMLCanvasElement, input: OverlayInput, project: (p: Float32Array) => Float32Array) {
  const ctx = canvas.getContext('2d');
  if (!ctx) return;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (input.arrows) drawArrows(ctx, input.arrows, project);
}

function drawArrows(ctx: CanvasRenderingContext2D, arrows: Float32Array, project: (p: Float32Array) => Float32Array) {
  const n = arrows.length / ARROW_FLOATS;
  if (!n) return;
  // Both ends of every arrow, projected in one call: 6 floats in, 4 pixels out per arrow.
  const points = new Float32Array(n * 6);
  for (let i = 0; i < n; i++) points.set(arrows.subarray(i * ARROW_FLOATS + 1, (i + 1) * ARROW_FLOATS), i * 6);
  const px = project(points);
  ctx.lineWidth = ARROW_LINE_PX;
  for (let i = 0; i < n; i++) {
    const [x0, y0, x1, y1] = px.subarray(i * 4, i * 4 + 4);
    if (![x0, y0, x1, y1].every(Number.isFinite)) continue;
    ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[arrows[i * ARROW_FLOATS]] ?? '#000';
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
    const a = Math.atan2(y1 - y0, x1 - x0);
    ctx.beginPath();
    ctx.moveTo(x1, y1);
    ctx.lineTo(x1 - ARROW_HEAD_PX * Math.cos(a - ARROW_HEAD_HALF_ANGLE_RAD), y1 - ARROW_HEAD_PX * Math.sin(a - ARROW_HEAD_HALF_ANGLE_RAD));
    ctx.lineTo(x1 - ARROW_HEAD_PX * Math.cos(a + ARROW_HEAD_HALF_ANGLE_RAD), y1 - ARROW_HEAD_PX * Math.sin(a + ARROW_HEAD_HALF_ANGLE_RAD));
    ctx.fill();
  }
}
