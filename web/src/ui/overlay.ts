// A transparent 2D canvas over the GPU view for the intention arrows (the GPU view draws goals and the skeleton
// itself, on WebGPU and WebGL2). The core projects every point.
import { SLOT_COLOURS } from './skeleton-view';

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
  const n = arrows.length / 7;
  if (!n) return;
  const points = new Float32Array(n * 6);
  for (let i = 0; i < n; i++) points.set(arrows.subarray(i * 7 + 1, i * 7 + 7), i * 6);
  const px = project(points);
  ctx.lineWidth = 3;
  for (let i = 0; i < n; i++) {
    const [x0, y0, x1, y1] = px.subarray(i * 4, i * 4 + 4);
    if (![x0, y0, x1, y1].every(Number.isFinite)) continue;
    ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[arrows[i * 7]] ?? '#000';
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
    const a = Math.atan2(y1 - y0, x1 - x0);
    ctx.beginPath();
    ctx.moveTo(x1, y1);
    ctx.lineTo(x1 - 10 * Math.cos(a - 0.4), y1 - 10 * Math.sin(a - 0.4));
    ctx.lineTo(x1 - 10 * Math.cos(a + 0.4), y1 - 10 * Math.sin(a + 0.4));
    ctx.fill();
  }
}
