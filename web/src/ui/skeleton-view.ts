// The 2D-canvas fallback view: a stick figure of canonical joint positions (Z-up metres) under an orbit camera
// that follows the pelvis, with goal markers, a pelvis trail and the intention arrows.
/** Index of the head joint in the canonical order. */
const HEAD = 15;
/** Parent of each canonical joint (−1 for the pelvis). */
export const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];
/** Pelvis positions the trail keeps (8 s at 30 fps). */
const TRAIL = 240;
const XY = 2;
const XYZ = 3;
/** The camera: its start, its orbit speed per pixel of drag, its limits, metres and radians. */
const START_YAW_RAD = -2.2;
const START_PITCH_RAD = 0.42;
const START_DISTANCE_M = 6;
const START_TARGET_HEIGHT_M = 0.9;
const YAW_RAD_PER_PX = 0.008;
const PITCH_RAD_PER_PX = 0.006;
const MIN_PITCH_RAD = 0.08;
const MAX_PITCH_RAD = 1.4;
const MIN_DISTANCE_M = 2;
const MAX_DISTANCE_M = 30;
/** Share of the way to the pelvis the camera target moves each frame when following (1 when snapping). */
const FOLLOW_RATE = 0.08;
/** Half the vertical field of view, radians. */
const HALF_FOV_RAD = 0.45;
/** Points nearer the camera plane than this are not drawn, metres. */
const NEAR_M = 0.1;
/** The floor grid: lines every metre, this many each side of the camera target. */
const GRID_HALF_LINES = 8;
/** The head's dot sits this far above the head joint, metres. */
const HEAD_DOT_LIFT_M = 0.08;
/** Arrow drawing, shared with the GPU view's overlay: line width, head length and half-angle. */
export const ARROW_LINE_PX = 3;
export const ARROW_HEAD_PX = 10;
export const ARROW_HEAD_HALF_ANGLE_RAD = 0.4;
/** Floats per goal marker (`slot, x, y, z, active`) and per arrow (`token, from xyz, to xyz`). */
const MARKER_FLOATS = 5;
const ARROW_FLOATS = 7;

/** Colours of the six goal slots and the orientation token, shared with the legend. */
/** Drawing sizes (CSS pixels) and colours of the 2D view. */
const GRID_LINE_PX = 1;
const TRAIL_LINE_PX = 2;
const BONE_LINE_PX = 4;
const SHADOW_RADII_PX: [number, number] = [28, 10];
const HEAD_DOT_RADIUS_PX = 7;
const MARKER_LINE_PX = 2;
const MARKER_FLOOR_RADII_PX: [number, number] = [14, 5];
const MARKER_DOT_RADIUS_PX = 6;
/** Opacity of a queued (not yet pursued) waypoint marker. */
const QUEUED_MARKER_ALPHA = 0.4;
const BACKGROUND = '#f7f8fa';
const GRID_COLOUR = '#dfe3e8';
const TRAIL_COLOUR = 'rgba(124, 58, 237, 0.45)';
const SHADOW_COLOUR = 'rgba(0,0,0,0.08)';
const LEFT_COLOUR = '#2563eb';
const RIGHT_COLOUR = '#dc2626';
const BODY_COLOUR = '#1d232b';
export const SLOT_COLOURS = ['#7c3aed', '#2563eb', '#dc2626', '#059669', '#0891b2', '#ea580c', '#111827'];

type V3 = [number, number, number];

export interface Overlay {
  /** `[slot, x, y, z, active]` per marker. */
  goals: Float32Array;
  /** `[token, from xyz, to xyz]` per active intention token. */
  arrows: Float32Array;
  showIntention: boolean;
}

export class SkeletonView {
  readonly backend = '2D canvas';
  private ctx: CanvasRenderingContext2D;
  private joints: string[] = [];
  private target: V3 = [0, 0, START_TARGET_HEIGHT_M];
  private yaw = START_YAW_RAD;
  private pitch = START_PITCH_RAD;
  private distance = START_DISTANCE_M;
  private trail = new Float32Array(TRAIL * XY);
  private trailLen = 0;
  private trailHead = 0;

  constructor(private canvas: HTMLCanvasElement) {
    const ctx = canvas.getContext('2d');
    if (!ctx) throw new Error('2D canvas unavailable');
    this.ctx = ctx;
  }

  setJoints(names: string[]) {
    this.joints = names;
  }

  orbit(dxPx: number, dyPx: number, zoom: number) {
    this.yaw -= dxPx * YAW_RAD_PER_PX;
    this.pitch = Math.min(MAX_PITCH_RAD, Math.max(MIN_PITCH_RAD, this.pitch + dyPx * PITCH_RAD_PER_PX));
    this.distance = Math.min(MAX_DISTANCE_M, Math.max(MIN_DISTANCE_M, this.distance * zoom));
  }

  /** Keeps the pelvis in view; `snap` jumps there (a new clip or restart). */
  follow(pose: Float32Array, snap = false) {
    const k = snap ? 1 : FOLLOW_RATE;
    this.target[0] += (pose[0] - this.target[0]) * k;
    this.target[1] += (pose[1] - this.target[1]) * k;
  }

  pushTrail(pose: Float32Array) {
    this.trail[this.trailHead * XY] = pose[0];
    this.trail[this.trailHead * XY + 1] = pose[1];
    this.trailHead = (this.trailHead + 1) % TRAIL;
    this.trailLen = Math.min(TRAIL, this.trailLen + 1);
  }

  clearTrail() {
    this.trailLen = 0;
    this.trailHead = 0;
  }

  /** Camera direction on the floor (for WASD steering relative to the view). */
  forwardOnFloor(): [number, number] {
    return [-Math.cos(this.yaw), -Math.sin(this.yaw)];
  }

  private basis() {
    const cp = Math.cos(this.pitch);
    const eye: V3 = [
      this.target[0] + this.distance * cp * Math.cos(this.yaw),
      this.target[1] + this.distance * cp * Math.sin(this.yaw),
      this.target[2] + this.distance * Math.sin(this.pitch),
    ];
    const f = norm([this.target[0] - eye[0], this.target[1] - eye[1], this.target[2] - eye[2]]);
    const r = norm([f[1], -f[0], 0]);
    const u: V3 = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    const focal = this.canvas.height / (2 * Math.tan(HALF_FOV_RAD));
    return { eye, f, r, u, focal };
  }

  /** The canvas pixel where world point `p` is drawn, or null behind the camera. */
  project(p: V3, b = this.basis()): [number, number] | null {
    const v: V3 = [p[0] - b.eye[0], p[1] - b.eye[1], p[2] - b.eye[2]];
    const z = dot(v, b.f);
    if (z < NEAR_M) return null;
    return [this.canvas.width / 2 + (b.focal * dot(v, b.r)) / z, this.canvas.height / 2 - (b.focal * dot(v, b.u)) / z];
  }

  /** The floor point (z = 0) under a canvas pixel, or null above the horizon. */
  floorPoint(xPx: number, yPx: number): [number, number] | null {
    const b = this.basis();
    const sx = (xPx - this.canvas.width / 2) / b.focal, sy = (this.canvas.height / 2 - yPx) / b.focal;
    const d: V3 = [b.f[0] + b.r[0] * sx + b.u[0] * sy, b.f[1] + b.r[1] * sx + b.u[1] * sy, b.f[2] + b.r[2] * sx + b.u[2] * sy];
    if (d[2] > -1e-4) return null;
    const t = -b.eye[2] / d[2];
    return [b.eye[0] + t * d[0], b.eye[1] + t * d[1]];
  }

  private line(a: V3, c: V3, b = this.basis()) {
    const p = this.project(a, b), q = this.project(c, b);
    if (!p || !q) return;
    this.ctx.beginPath(); this.ctx.moveTo(p[0], p[1]); this.ctx.lineTo(q[0], q[1]); this.ctx.stroke();
  }

  draw(pose: Float32Array, overlay: Overlay | null) {
    const { ctx, canvas } = this;
    const b = this.basis();
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    // Floor grid, 1 m, around the camera target.
    ctx.strokeStyle = GRID_COLOUR;
    ctx.lineWidth = GRID_LINE_PX;
    const cx = Math.round(this.target[0]), cy = Math.round(this.target[1]);
    const g = GRID_HALF_LINES;
    for (let i = -g; i <= g; i++) {
      this.line([cx + i, cy - g, 0], [cx + i, cy + g, 0], b);
      this.line([cx - g, cy + i, 0], [cx + g, cy + i, 0], b);
    }
    // Pelvis trail on the floor.
    ctx.strokeStyle = TRAIL_COLOUR;
    ctx.lineWidth = TRAIL_LINE_PX;
    ctx.beginPath();
    for (let i = 0; i < this.trailLen; i++) {
      const k = (this.trailHead - this.trailLen + i + TRAIL) % TRAIL;
      const p = this.project([this.trail[k * XY], this.trail[k * XY + 1], 0], b);
      if (!p) continue;
      if (i === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
    }
    ctx.stroke();
    if (overlay) this.drawGoals(overlay.goals, b);
    // Shadow, then bones.
    const pelvisFloor = this.project([pose[0], pose[1], 0], b);
    if (pelvisFloor) {
      ctx.fillStyle = SHADOW_COLOUR;
      ctx.beginPath(); ctx.ellipse(pelvisFloor[0], pelvisFloor[1], ...SHADOW_RADII_PX, 0, 0, Math.PI * 2); ctx.fill();
    }
    ctx.lineWidth = BONE_LINE_PX;
    ctx.lineCap = 'round';
    for (let j = 1; j < PARENTS.length; j++) {
      const p = PARENTS[j];
      ctx.strokeStyle = this.joints[j]?.startsWith('left') ? LEFT_COLOUR : this.joints[j]?.startsWith('right') ? RIGHT_COLOUR : BODY_COLOUR;
      this.line([pose[p * XYZ], pose[p * XYZ + 1], pose[p * XYZ + 2]], [pose[j * XYZ], pose[j * XYZ + 1], pose[j * XYZ + 2]], b);
    }
    const h = HEAD * XYZ;
    const head = this.project([pose[h], pose[h + 1], pose[h + 2] + HEAD_DOT_LIFT_M], b);
    if (head) { ctx.fillStyle = BODY_COLOUR; ctx.beginPath(); ctx.arc(head[0], head[1], HEAD_DOT_RADIUS_PX, 0, Math.PI * 2); ctx.fill(); }
    if (overlay?.showIntention) this.drawArrows(overlay.arrows, b);
    ctx.lineWidth = GRID_LINE_PX;
  }

  private drawGoals(goals: Float32Array, b: ReturnType<SkeletonView['basis']>) {
    const { ctx } = this;
    for (let i = 0; i + MARKER_FLOATS - 1 < goals.length; i += MARKER_FLOATS) {
      const slot = goals[i], x = goals[i + 1], y = goals[i + 2], z = goals[i + 3], active = goals[i + 4] > 0;
      ctx.globalAlpha = active ? 1 : QUEUED_MARKER_ALPHA;
      ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[slot] ?? '#000';
      ctx.lineWidth = MARKER_LINE_PX;
      const floor = this.project([x, y, 0], b), top = this.project([x, y, z], b);
      if (floor) { ctx.beginPath(); ctx.ellipse(floor[0], floor[1], ...MARKER_FLOOR_RADII_PX, 0, 0, Math.PI * 2); ctx.stroke(); }
      this.line([x, y, 0], [x, y, z], b);
      if (top) { ctx.beginPath(); ctx.arc(top[0], top[1], MARKER_DOT_RADIUS_PX, 0, Math.PI * 2); ctx.fill(); }
    }
    ctx.globalAlpha = 1;
  }

  private drawArrows(arrows: Float32Array, b: ReturnType<SkeletonView['basis']>) {
    const { ctx } = this;
    ctx.lineWidth = ARROW_LINE_PX;
    for (let i = 0; i + ARROW_FLOATS - 1 < arrows.length; i += ARROW_FLOATS) {
      const t = arrows[i];
      const from = this.project([arrows[i + 1], arrows[i + 2], arrows[i + 3]], b);
      const to = this.project([arrows[i + 4], arrows[i + 5], arrows[i + 6]], b);
      if (!from || !to) continue;
      ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[t] ?? '#000';
      ctx.beginPath(); ctx.moveTo(from[0], from[1]); ctx.lineTo(to[0], to[1]); ctx.stroke();
      const a = Math.atan2(to[1] - from[1], to[0] - from[0]);
      ctx.beginPath();
      ctx.moveTo(to[0], to[1]);
      ctx.lineTo(to[0] - ARROW_HEAD_PX * Math.cos(a - ARROW_HEAD_HALF_ANGLE_RAD), to[1] - ARROW_HEAD_PX * Math.sin(a - ARROW_HEAD_HALF_ANGLE_RAD));
      ctx.lineTo(to[0] - ARROW_HEAD_PX * Math.cos(a + ARROW_HEAD_HALF_ANGLE_RAD), to[1] - ARROW_HEAD_PX * Math.sin(a + ARROW_HEAD_HALF_ANGLE_RAD));
      ctx.fill();
    }
  }
}

function dot(a: V3, b: V3) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

function norm(v: V3): V3 {
  const l = Math.hypot(v[0], v[1], v[2]) || 1;
  return [v[0] / l, v[1] / l, v[2] / l];
}
