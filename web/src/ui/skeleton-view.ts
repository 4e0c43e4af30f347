// A stick-figure view of canonical joint positions (Z-up metres), in a fixed three-quarter perspective.
const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];

export class SkeletonView {
  private ctx: CanvasRenderingContext2D;
  private centre = { x: 0, y: 0 };
  private joints: string[] = [];

  constructor(private canvas: HTMLCanvasElement) {
    const ctx = canvas.getContext('2d');
    if (!ctx) throw new Error('2D canvas unavailable');
    this.ctx = ctx;
  }

  setJoints(names: string[]) {
    this.joints = names;
  }

  /** Centres the view on the clip's mean pelvis position. */
  fit(positions: Float32Array) {
    const frames = positions.length / 66;
    let x = 0, y = 0;
    for (let f = 0; f < frames; f++) { x += positions[f * 66]; y += positions[f * 66 + 1]; }
    this.centre = { x: x / Math.max(1, frames), y: y / Math.max(1, frames) };
  }

  private project(x: number, y: number, z: number): [number, number] {
    // Camera 6 m away looking at the clip centre from the front-left, 1 m up.
    const yaw = -0.6, dist = 6, f = 700;
    const dx = x - this.centre.x, dy = y - this.centre.y;
    const cx = Math.cos(yaw) * dx + Math.sin(yaw) * dy;
    const depth = -Math.sin(yaw) * dx + Math.cos(yaw) * dy + dist;
    const s = f / Math.max(0.5, depth);
    return [this.canvas.width / 2 + cx * s, this.canvas.height * 0.8 - (z - 0.2) * s];
  }

  draw(pose: Float32Array) {
    const { ctx, canvas } = this;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.strokeStyle = '#e3e6ea';
    for (let i = -5; i <= 5; i++) {
      for (const [a, b] of [[[i, -5], [i, 5]], [[-5, i], [5, i]]]) {
        const p = this.project(this.centre.x + a[0], this.centre.y + a[1], 0);
        const q = this.project(this.centre.x + b[0], this.centre.y + b[1], 0);
        ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
      }
    }
    ctx.lineWidth = 4;
    ctx.lineCap = 'round';
    for (let j = 1; j < PARENTS.length; j++) {
      const p = PARENTS[j];
      const a = this.project(pose[p * 3], pose[p * 3 + 1], pose[p * 3 + 2]);
      const b = this.project(pose[j * 3], pose[j * 3 + 1], pose[j * 3 + 2]);
      ctx.strokeStyle = this.joints[j]?.startsWith('left') ? '#2563eb' : this.joints[j]?.startsWith('right') ? '#dc2626' : '#1d232b';
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    }
    ctx.lineWidth = 1;
  }
}
