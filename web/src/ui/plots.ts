// Small live plots of a few series over the last frames (Mahalanobis distance, distance to each goal), with a
// time axis in seconds before now.
/** Room above the plotted lines for the label, and below them for the time axis, canvas pixels. */
const PLOT_TOP_PX = 14;
const AXIS_HEIGHT_PX = 14;
const TICK_PX = 3;
/** Time between axis ticks, seconds. */
const TICK_SECS = 2;
/** A tick label nearer the left edge than this is left-aligned so it stays on the canvas. */
const LABEL_EDGE_PX = 16;
const LABEL_FONT = '10px system-ui, sans-serif';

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

  /** `spanSecs`: the time the plot's width covers (its capacity in simulation steps). */
  draw(spanSecs: number) {
    const { ctx, canvas } = this;
    const w = canvas.width, h = canvas.height;
    const plotTop = PLOT_TOP_PX, plotBottom = h - AXIS_HEIGHT_PX;
    ctx.clearRect(0, 0, w, h);
    ctx.fillStyle = '#fff';
    ctx.fillRect(0, 0, w, h);
    let max = 0;
    for (const d of this.data) for (let i = 0; i < this.len; i++) {
      const v = d[(this.head - this.len + i + this.capacity) % this.capacity];
      if (Number.isFinite(v)) max = Math.max(max, v);
    }
    const top = max > 0 ? max * 1.1 : 1;
    // The newest sample sits at the right edge: a plot fills from the right, so x always reads as time before now.
    const xOf = (i: number) => ((this.capacity - this.len + i) / (this.capacity - 1)) * w;
    this.drawTimeAxis(spanSecs, plotBottom);
    ctx.lineWidth = 1.5;
    this.data.forEach((d, s) => {
      ctx.strokeStyle = this.colours[s];
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < this.len; i++) {
        const v = d[(this.head - this.len + i + this.capacity) % this.capacity];
        if (!Number.isFinite(v)) { pen = false; continue; }
        const x = xOf(i), y = plotBottom - (v / top) * (plotBottom - plotTop);
        if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        pen = true;
      }
      ctx.stroke();
    });
    ctx.fillStyle = '#4b5563';
    ctx.font = LABEL_FONT;
    ctx.textAlign = 'left';
    ctx.fillText(`${this.label}  max ${top.toFixed(2)}`, 4, 11);
  }

  /** Ticks every TICK_SECS along the bottom, labelled in seconds before now ("now" at the right edge). */
  private drawTimeAxis(spanSecs: number, axisY: number) {
    const { ctx, canvas } = this;
    const w = canvas.width;
    ctx.strokeStyle = '#d0d4da';
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(0, axisY + 0.5);
    ctx.lineTo(w, axisY + 0.5);
    ctx.stroke();
    ctx.fillStyle = '#6b7280';
    ctx.font = LABEL_FONT;
    for (let ago = 0; ago <= spanSecs + 1e-9; ago += TICK_SECS) {
      const x = w - (ago / spanSecs) * w;
      ctx.beginPath();
      ctx.moveTo(Math.round(x) + 0.5, axisY);
      ctx.lineTo(Math.round(x) + 0.5, axisY + TICK_PX);
      ctx.stroke();
      ctx.textAlign = ago === 0 ? 'right' : x < LABEL_EDGE_PX ? 'left' : 'center';
      ctx.fillText(ago === 0 ? 'now' : `−${ago} s`, ago === 0 ? w - 2 : x, axisY + AXIS_HEIGHT_PX - 2);
    }
  }
}
