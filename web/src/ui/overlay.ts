// A transparent 2D canvas over the GPU view for the intention arrows and the finishing pass's teaching marks
// (the GPU view draws goals and the skeleton itself, on WebGPU and WebGL2). The core projects every point.
import { CONTROLLABLE, canonicalJointNames } from '../core';
import { FINISH_LOCK, FINISH_REACH } from './readouts';
import { ARROW_HEAD_HALF_ANGLE_RAD, ARROW_HEAD_PX, ARROW_LINE_PX, SLOT_COLOURS } from './skeleton-view';

/** Floats per arrow: token, from xyz, to xyz. */
const ARROW_FLOATS = 7;
const XYZ = 3;
/** A planted foot's mark on the floor, and the ring whose filled arc is a joint's IK blend weight, pixels. */
const PLANTED_RADIUS_PX = 7;
const PLANTED_COLOUR = '#f59e0b';
const IK_RING_RADIUS_PX = 11;
const IK_RING_LINE_PX = 3;
/** Weights under this are not drawn (a blend fading out). */
const MIN_WEIGHT = 0.05;
const FEET = ['left_ankle', 'right_ankle'] as const;

export interface OverlayInput {
  /** `[token, from xyz, to xyz]` per active intention token, or null to hide the arrows. */
  arrows: Float32Array | null;
  /** The finishing pass's report (`Studio.finishingReport()`) and the shown joint positions, or null when off. */
  finishing: { report: Float32Array | number[]; positions: Float32Array } | null;
}

export function drawOverlay(canvas: HTMLCanvasElement, input: OverlayInput, project: (p: Float32Array) => Float32Array) {
  const ctx = canvas.getContext('2d');
  if (!ctx) return;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (input.finishing) drawFinishing(ctx, input.finishing.report, input.finishing.positions, project);
  if (input.arrows) drawArrows(ctx, input.arrows, project);
}

/** Planted feet as discs on the floor under the ankle (opacity: the lock's blend weight) and, on each joint the
 * pass reaches with, a ring whose filled arc is its IK blend weight. */
function drawFinishing(
  ctx: CanvasRenderingContext2D,
  report: Float32Array | number[],
  positions: Float32Array,
  project: (p: Float32Array) => Float32Array,
) {
  const names = canonicalJointNames();
  const at = (name: string, floor: boolean) => {
    const j = names.indexOf(name) * XYZ;
    return [positions[j], positions[j + 1], floor ? 0 : positions[j + 2]];
  };
  const marks: { xyz: number[]; weight: number; kind: 'foot' | 'ik'; slot: number }[] = [];
  FEET.forEach((foot, i) => marks.push({ xyz: at(foot, true), weight: report[FINISH_LOCK + i], kind: 'foot', slot: i }));
  CONTROLLABLE.forEach((joint, slot) => marks.push({ xyz: at(joint, false), weight: report[FINISH_REACH + slot], kind: 'ik', slot }));
  const shown = marks.filter((m) => m.weight > MIN_WEIGHT);
  if (!shown.length) return;
  const px = project(new Float32Array(shown.flatMap((m) => m.xyz)));
  shown.forEach((m, i) => {
    const [x, y] = [px[i * 2], px[i * 2 + 1]];
    if (!Number.isFinite(x) || !Number.isFinite(y)) return;
    ctx.globalAlpha = Math.min(1, m.weight);
    if (m.kind === 'foot') {
      ctx.fillStyle = PLANTED_COLOUR;
      ctx.beginPath(); ctx.ellipse(x, y, PLANTED_RADIUS_PX, PLANTED_RADIUS_PX * 0.5, 0, 0, Math.PI * 2); ctx.fill();
    } else {
      ctx.globalAlpha = 1;
      ctx.lineWidth = IK_RING_LINE_PX;
      ctx.strokeStyle = SLOT_COLOURS[m.slot] ?? '#000';
      ctx.beginPath(); ctx.arc(x, y, IK_RING_RADIUS_PX, -Math.PI / 2, -Math.PI / 2 + Math.PI * 2 * Math.min(1, m.weight)); ctx.stroke();
    }
  });
  ctx.globalAlpha = 1;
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
