// A transparent 2D canvas over the GPU view: the intention arrows always, and the goal markers and the
// skeleton where the GPU view cannot draw them (WebGL2). The core projects every point.
import { SLOT_COLOURS } from './skeleton-view';

const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];

export interface OverlayInput {
  /** `[token, from xyz, to xyz]` per active intention token, or null to hide the arrows. */
  arrows: Float32Array | null;
  /** `[slot, x, y, z, active]` per goal marker, or null when the GPU view draws them. */
  goals: Float32Array | null;
  /** 22 × xyz joint positions to draw as a skeleton, or null. */
  skeleton: Float32Array | null;
}

export function drawOverlay(canvas: HTMLCanvasElement, input: OverlayInput, project: (p: Float32Array) => Float32Array) {
  const ctx = canvas.getContext('2d');
  if (!ctx) return;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (input.skeleton) drawSkeleton(ctx, project(input.skeleton));
  if (input.goals) drawGoals(ctx, input.goals, project);
  if (input.arrows) drawArrows(ctx, input.arrows, project);
}

function drawSkeleton(ctx: CanvasRenderingContext2D, px: Float32Array) {
  ctx.lineWidth = 4;
  ctx.lineCap = 'round';
  ctx.strokeStyle = '#1d232b';
  for (let j = 1; j < PARENTS.length; j++) {
    const p = PARENTS[j];
    const a = [px[p * 2], px[p * 2 + 1]], b = [px[j * 2], px[j * 2 + 1]];
    if (![...a, ...b].every(Number.isFinite)) continue;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }
}

function drawGoals(ctx: CanvasRenderingContext2D, goals: Float32Array, project: (p: Float32Array) => Float32Array) {
  const n = goals.length / 5;
  const points = new Float32Array(n * 6);
  for (let i = 0; i < n; i++) points.set([goals[i * 5 + 1], goals[i * 5 + 2], 0, goals[i * 5 + 1], goals[i * 5 + 2], goals[i * 5 + 3]], i * 6);
  const px = project(points);
  ctx.lineWidth = 2;
  for (let i = 0; i < n; i++) {
    const [fx, fy, tx, ty] = px.subarray(i * 4, i * 4 + 4);
    if (![fx, fy, tx, ty].every(Number.isFinite)) continue;
    ctx.globalAlpha = goals[i * 5 + 4] > 0 ? 1 : 0.4;
    ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[goals[i * 5]] ?? '#000';
    ctx.beginPath(); ctx.ellipse(fx, fy, 14, 5, 0, 0, Math.PI * 2); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(fx, fy); ctx.lineTo(tx, ty); ctx.stroke();
    ctx.beginPath(); ctx.arc(tx, ty, 6, 0, Math.PI * 2); ctx.fill();
  }
  ctx.globalAlpha = 1;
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
