// Small live plots of a few series over the last frames (Mahalanobis distance, distance to each goal).
export class LivePlot {
  private ctx: CanvasRenderingContext2D;
  private data: Float32Array[];
  private head = 0;
  private len = 0;

  constructor(private canvas: HTMLCanvasElement, private colours: string[], private capacity = 300, private label = '') {
    const ctx = canvas.getContext('2d');
    if (!ctx) throw new Error('2D canvas unavailable');
    this.ctx = ctx;
    this.data = colours.map(() => new Float32Array(capacity).fill(NaN));
  }

  push(values: ArrayLike<number>) {
    for (let s = 0; s < this.data.length; s++) this.data[s][this.head] = values[s] ?? NaN;
    this.head = (this.head + 1) % this.capacity;
    this.len = Math.min(this.capacity, this.len + 1);
  }

  clear() {
    this.len = 0;
    this.head = 0;
  }

  latest(series: number): number {
    return this.len ? this.data[series][(this.head - 1 + this.capacity) % this.capacity] : NaN;
  }

  draw() {
    const { ctx, canvas } = this;
    const w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    ctx.fillStyle = '#fff';
    ctx.fillRect(0, 0, w, h);
    let max = 0;
    for (const d of this.data) for (let i = 0; i < this.len; i++) {
      const v = d[(this.head - this.len + i + this.capacity) % this.capacity];
      if (Number.isFinite(v)) max = Math.max(max, v);
    }
    const top = max > 0 ? max * 1.1 : 1;
    ctx.lineWidth = 1.5;
    this.data.forEach((d, s) => {
      ctx.strokeStyle = this.colours[s];
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < this.len; i++) {
        const v = d[(this.head - this.len + i + this.capacity) % this.capacity];
        if (!Number.isFinite(v)) { pen = false; continue; }
        const x = (i / (this.capacity - 1)) * w, y = h - 2 - (v / top) * (h - 14);
        if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        pen = true;
      }
      ctx.stroke();
    });
    ctx.fillStyle = '#4b5563';
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillText(`${this.label}  max ${top.toFixed(2)}`, 4, 11);
  }
}
