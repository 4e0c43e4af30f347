// The 2D-canvas fallback view: a stick figure of canonical joint positions (Z-up metres) under an orbit camera
// that follows the pelvis, with goal markers, a pelvis trail and the intention arrows.
const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];
const TRAIL = 240;

/** Colours of the six goal slots and the orientation token, shared with the legend. */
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
  private target: V3 = [0, 0, 0.9];
  private yaw = -2.2;
  private pitch = 0.42;
  private distance = 6;
  private trail = new Float32Array(TRAIL * 2);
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
    this.yaw -= dxPx * 0.008;
    this.pitch = Math.min(1.4, Math.max(0.08, this.pitch + dyPx * 0.006));
    this.distance = Math.min(30, Math.max(2, this.distance * zoom));
  }

  /** Keeps the pelvis in view; `snap` jumps there (a new clip or restart). */
  follow(pose: Float32Array, snap = false) {
    const k = snap ? 1 : 0.08;
    this.target[0] += (pose[0] - this.target[0]) * k;
    this.target[1] += (pose[1] - this.target[1]) * k;
  }

  pushTrail(pose: Float32Array) {
    this.trail[this.trailHead * 2] = pose[0];
    this.trail[this.trailHead * 2 + 1] = pose[1];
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
    const focal = this.canvas.height / (2 * Math.tan(0.45));
    return { eye, f, r, u, focal };
  }

  private project(p: V3, b = this.basis()): [number, number] | null {
    const v: V3 = [p[0] - b.eye[0], p[1] - b.eye[1], p[2] - b.eye[2]];
    const z = dot(v, b.f);
    if (z < 0.1) return null;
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
    ctx.fillStyle = '#f7f8fa';
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    // Floor grid, 1 m, around the camera target.
    ctx.strokeStyle = '#dfe3e8';
    ctx.lineWidth = 1;
    const cx = Math.round(this.target[0]), cy = Math.round(this.target[1]);
    for (let i = -8; i <= 8; i++) {
      this.line([cx + i, cy - 8, 0], [cx + i, cy + 8, 0], b);
      this.line([cx - 8, cy + i, 0], [cx + 8, cy + i, 0], b);
    }
    // Pelvis trail on the floor.
    ctx.strokeStyle = 'rgba(124, 58, 237, 0.45)';
    ctx.lineWidth = 2;
    ctx.beginPath();
    for (let i = 0; i < this.trailLen; i++) {
      const k = (this.trailHead - this.trailLen + i + TRAIL) % TRAIL;
      const p = this.project([this.trail[k * 2], this.trail[k * 2 + 1], 0], b);
      if (!p) continue;
      if (i === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
    }
    ctx.stroke();
    if (overlay) this.drawGoals(overlay.goals, b);
    // Shadow, then bones.
    const pelvisFloor = this.project([pose[0], pose[1], 0], b);
    if (pelvisFloor) {
      ctx.fillStyle = 'rgba(0,0,0,0.08)';
      ctx.beginPath(); ctx.ellipse(pelvisFloor[0], pelvisFloor[1], 28, 10, 0, 0, Math.PI * 2); ctx.fill();
    }
    ctx.lineWidth = 4;
    ctx.lineCap = 'round';
    for (let j = 1; j < PARENTS.length; j++) {
      const p = PARENTS[j];
      ctx.strokeStyle = this.joints[j]?.startsWith('left') ? '#2563eb' : this.joints[j]?.startsWith('right') ? '#dc2626' : '#1d232b';
      this.line([pose[p * 3], pose[p * 3 + 1], pose[p * 3 + 2]], [pose[j * 3], pose[j * 3 + 1], pose[j * 3 + 2]], b);
    }
    const head = this.project([pose[45], pose[46], pose[47] + 0.08], b);
    if (head) { ctx.fillStyle = '#1d232b'; ctx.beginPath(); ctx.arc(head[0], head[1], 7, 0, Math.PI * 2); ctx.fill(); }
    if (overlay?.showIntention) this.drawArrows(overlay.arrows, b);
    ctx.lineWidth = 1;
  }

  private drawGoals(goals: Float32Array, b: ReturnType<SkeletonView['basis']>) {
    const { ctx } = this;
    for (let i = 0; i + 4 < goals.length; i += 5) {
      const slot = goals[i], x = goals[i + 1], y = goals[i + 2], z = goals[i + 3], active = goals[i + 4] > 0;
      ctx.globalAlpha = active ? 1 : 0.4;
      ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[slot] ?? '#000';
      ctx.lineWidth = 2;
      const floor = this.project([x, y, 0], b), top = this.project([x, y, z], b);
      if (floor) { ctx.beginPath(); ctx.ellipse(floor[0], floor[1], 14, 5, 0, 0, Math.PI * 2); ctx.stroke(); }
      this.line([x, y, 0], [x, y, z], b);
      if (top) { ctx.beginPath(); ctx.arc(top[0], top[1], 6, 0, Math.PI * 2); ctx.fill(); }
    }
    ctx.globalAlpha = 1;
  }

  private drawArrows(arrows: Float32Array, b: ReturnType<SkeletonView['basis']>) {
    const { ctx } = this;
    ctx.lineWidth = 3;
    for (let i = 0; i + 6 < arrows.length; i += 7) {
      const t = arrows[i];
      const from = this.project([arrows[i + 1], arrows[i + 2], arrows[i + 3]], b);
      const to = this.project([arrows[i + 4], arrows[i + 5], arrows[i + 6]], b);
      if (!from || !to) continue;
      ctx.strokeStyle = ctx.fillStyle = SLOT_COLOURS[t] ?? '#000';
      ctx.beginPath(); ctx.moveTo(from[0], from[1]); ctx.lineTo(to[0], to[1]); ctx.stroke();
      const a = Math.atan2(to[1] - from[1], to[0] - from[0]);
      ctx.beginPath();
      ctx.moveTo(to[0], to[1]);
      ctx.lineTo(to[0] - 10 * Math.cos(a - 0.4), to[1] - 10 * Math.sin(a - 0.4));
      ctx.lineTo(to[0] - 10 * Math.cos(a + 0.4), to[1] - 10 * Math.sin(a + 0.4));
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
