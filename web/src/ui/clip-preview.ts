// The clip preview: a BVH file (picked or dropped; opened in the style worker, so a long file never freezes the
// page) or the last seconds of live motion, on the canonical rig, trimmed with two sliders and played in the view
// until it is fitted as a style or closed. Also the side-by-side preview: the active style's source clip beside
// the live, styled character, side views of both.
import { canonicalJointNames, type MotionClip } from '../core';
import { SIM_FPS, framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import { byId, errorMessage, onFilePicked, setStatus } from './dom';
import { readFile } from './files';
import { PARENTS } from './skeleton-view';
import { StyleFitting } from './style-fitting';
import type { CharacterView, Shown } from './view';

/** "Record" opens this much of the live motion, seconds. */
const RECORD_SECS = 10;
/** The trim sliders keep at least this many frames between them. */
const MIN_TRIM_FRAMES = 2;
const XYZ = 3;

interface Playing { clip: MotionClip; positions: Float32Array; frames: number; frame: number; playing: boolean; snap: boolean }

export class ClipPreview {
  /** The clip being trimmed (freed when replaced or closed). */
  private pending: MotionClip | null = null;
  private preview: Playing | null = null;
  private readonly floatsPerFrame = canonicalJointNames().length * XYZ;
  /** The style worker: opening BVH files here, fitting styles in the library. */
  readonly fitting = new StyleFitting();

  constructor(private readonly session: Session, private readonly view: CharacterView) {
    onFilePicked('file', (f) => this.openBvh(f));
    const drop = byId('drop');
    drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('dragging'); });
    drop.addEventListener('dragleave', () => drop.classList.remove('dragging'));
    drop.addEventListener('drop', (e) => {
      e.preventDefault();
      drop.classList.remove('dragging');
      const f = e.dataTransfer?.files[0];
      if (f) void this.openBvh(f);
    });
    byId('record').addEventListener('click', () => this.record());
    for (const id of ['trim-start', 'trim-end'] as const) byId(id).addEventListener('input', () => this.trimChanged(id));
    byId('preview').addEventListener('click', () => {
      if (this.preview) this.preview.playing = !this.preview.playing;
      byId('preview').textContent = this.preview?.playing ? 'Stop preview' : 'Preview';
    });
  }

  /** The clip being trimmed, or null. */
  get clip(): MotionClip | null {
    return this.pending;
  }

  get playing(): boolean {
    return !!this.preview?.playing;
  }

  /** The trim range, frames [start, end). */
  trimRange(): [number, number] {
    return [Number(byId<HTMLInputElement>('trim-start').value), Number(byId<HTMLInputElement>('trim-end').value)];
  }

  /** Plays the trimmed range on by `dtSecs`, looping. */
  advance(dtSecs: number) {
    if (!this.preview?.playing) return;
    this.preview.frame = (this.preview.frame + dtSecs * SIM_FPS) % this.preview.frames;
  }

  /** The clip frame to show while the preview plays, else null. */
  shown(): Shown | null {
    const p = this.preview;
    if (!p?.playing) return null;
    const frame = Math.floor(p.frame) + this.trimRange()[0];
    return {
      kind: 'clip', clip: p.clip, frame, snap: p.snap, snapped: () => { p.snap = false; },
      positions: p.positions.subarray(frame * this.floatsPerFrame, (frame + 1) * this.floatsPerFrame),
    };
  }

  /** Ends the preview and frees the clip; the view goes back to the live character. */
  close() {
    this.preview = null;
    this.pending?.free();
    this.pending = null;
    byId('trim').hidden = true;
    this.view.snapTo(this.session.studio.positions());
  }

  private async openBvh(file: File) {
    const bytes = await readFile(file);
    const box = byId('fit-progress');
    box.hidden = false;
    const bar = box.querySelector('progress')!, text = box.querySelector('span')!;
    let clip: MotionClip;
    try {
      clip = await this.fitting.open(bytes, (stage, fraction) => {
        bar.value = fraction;
        text.textContent = `${file.name}: ${stage}…`;
      });
    } catch (e) {
      // Nothing changes: the library, the active style and any clip being trimmed stay as they were.
      setStatus(`${file.name}: ${errorMessage(e)}`, true);
      return;
    } finally {
      box.hidden = true;
    }
    this.open(clip, file.name.replace(/\.bvh$/i, ''));
    setStatus(`${file.name}: ${clip.frameCount} frames on the canonical rig. Trim it and fit the style.`);
  }

  private record() {
    try {
      const clip = this.session.studio.recentClip(RECORD_SECS * SIM_FPS);
      this.open(clip, `recorded ${new Date().toLocaleTimeString()}`);
      setStatus(`Recorded ${clip.frameCount} frames of the live motion. Trim it and fit the style.`);
    } catch (e) {
      setStatus(errorMessage(e), true);
    }
  }

  private open(clip: MotionClip, name: string) {
    this.pending?.free();
    this.pending = clip;
    const frames = clip.frameCount;
    this.preview = { clip, positions: clip.positions(), frames, frame: 0, playing: true, snap: true };
    byId('preview').textContent = 'Stop preview';
    byId('trim').hidden = false;
    byId('clip-info').textContent = JSON.stringify(JSON.parse(clip.info()));
    const start = byId<HTMLInputElement>('trim-start'), end = byId<HTMLInputElement>('trim-end');
    start.max = end.max = String(frames);
    start.value = '0';
    end.value = String(frames);
    byId<HTMLInputElement>('style-name').value = name;
    this.trimChanged('trim-end');
    this.view.snapTo(this.preview.positions);
  }

  /** Keeps MIN_TRIM_FRAMES between the sliders (moving the other one), shows the range, restarts the preview. */
  private trimChanged(which: 'trim-start' | 'trim-end') {
    const start = byId<HTMLInputElement>('trim-start'), end = byId<HTMLInputElement>('trim-end');
    if (Number(end.value) - Number(start.value) < MIN_TRIM_FRAMES) {
      if (which === 'trim-start') start.value = String(Math.max(0, Number(end.value) - MIN_TRIM_FRAMES));
      else end.value = String(Math.min(Number(end.max), Number(start.value) + MIN_TRIM_FRAMES));
    }
    const [a, b] = this.trimRange();
    byId('trim-start-v').textContent = `${framesToSecs(a).toFixed(2)} s`;
    byId('trim-end-v').textContent = `${framesToSecs(b).toFixed(2)} s (${b - a} frames)`;
    if (this.preview) { this.preview.frames = b - a; this.preview.frame = 0; }
  }
}

/** Pixels per metre of the side-by-side figures, and their feet's height above the canvas bottom. */
const SIDE_PX_PER_M = 70;
const SIDE_FLOOR_PX = 12;
const LEFT_HIP = 1, RIGHT_HIP = 2;

/** Draws one canonical pose (positions, Z-up metres) from the side, pelvis-centred at `centreX`: the body's own
 * forward (from the hips) to the right. */
function drawSide(g: CanvasRenderingContext2D, p: ArrayLike<number>, centreX: number, colour: string) {
  const ax = p[LEFT_HIP * XYZ] - p[RIGHT_HIP * XYZ], ay = p[LEFT_HIP * XYZ + 1] - p[RIGHT_HIP * XYZ + 1];
  // forward = across × up, horizontal
  let fx = ay, fy = -ax;
  const len = Math.hypot(fx, fy) || 1;
  fx /= len; fy /= len;
  const floor = g.canvas.height - SIDE_FLOOR_PX;
  const x = (j: number) => centreX + SIDE_PX_PER_M * ((p[j * XYZ] - p[0]) * fx + (p[j * XYZ + 1] - p[1]) * fy);
  const y = (j: number) => floor - SIDE_PX_PER_M * p[j * XYZ + 2];
  g.strokeStyle = colour;
  g.lineWidth = 2;
  g.beginPath();
  for (let j = 1; j < PARENTS.length; j++) {
    g.moveTo(x(PARENTS[j]), y(PARENTS[j]));
    g.lineTo(x(j), y(j));
  }
  g.stroke();
}

/** The side-by-side preview of a captured style: its source clip (left, looping) and the live styled character
 * (right), drawn on their own canvas while a style is active. */
export class SideBySide {
  private source: Float32Array | null = null;
  private frames = 0;
  private startMs = 0;
  private raf = 0;
  private readonly floatsPerFrame = canonicalJointNames().length * XYZ;

  constructor(private readonly session: Session) {}

  show(positions: Float32Array, frames: number) {
    this.source = positions;
    this.frames = frames;
    this.startMs = performance.now();
    byId('style-side').hidden = false;
    if (!this.raf) this.raf = requestAnimationFrame(() => this.draw());
  }

  hide() {
    this.source = null;
    byId('style-side').hidden = true;
    if (this.raf) cancelAnimationFrame(this.raf);
    this.raf = 0;
  }

  private draw() {
    this.raf = 0;
    const canvas = byId<HTMLCanvasElement>('style-side-canvas');
    const g = canvas.getContext('2d');
    if (!g || !this.source || this.frames < 1) return;
    g.clearRect(0, 0, canvas.width, canvas.height);
    const frame = Math.floor(((performance.now() - this.startMs) / 1000) * SIM_FPS) % this.frames;
    drawSide(g, this.source.subarray(frame * this.floatsPerFrame, (frame + 1) * this.floatsPerFrame), canvas.width * 0.27, '#6b7280');
    // A view into the core's memory: read at once.
    drawSide(g, this.session.studio.positions(), canvas.width * 0.73, '#2563eb');
    this.raf = requestAnimationFrame(() => this.draw());
  }
}
