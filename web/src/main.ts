// The page: the live character (click to send it somewhere, waypoints, WASD, in-betweening), RGF settings,
// style capture from BVH with a persistent library, teaching overlays, export and a frame-time readout.
import {
  CONTROLLABLE, DIAG, canonicalJointNames, coreBuild, hasGpuRenderer, clipFromBvh, createGpuView, createStudio, loadCore,
  type GpuView, type Keyframe, type ModelFiles, type MotionClip, type Studio,
} from './core';
import { SkeletonView, SLOT_COLOURS } from './ui/skeleton-view';
import { LivePlot } from './ui/plots';
import { drawOverlay } from './ui/overlay';
import { download, readFile } from './ui/files';
import { deleteStyle, libraryFile, listStyles, newId, parseLibraryFile, saveStyle, type StyleRecord } from './ui/styles';

const FPS = 30;
const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const status = $<HTMLParagraphElement>('status');

function setStatus(text: string, error = false) {
  status.textContent = text;
  status.classList.toggle('error', error);
}

async function fetchBytes(url: string): Promise<Uint8Array> {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return new Uint8Array(await r.arrayBuffer());
}

async function fetchText(url: string): Promise<string> {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return r.text();
}

async function loadModel(): Promise<ModelFiles> {
  const [onnx, metadata, keyframes] = await Promise.all([
    fetchBytes('/models/comet.onnx'), fetchText('/models/comet.json'), fetchText('/models/keyframes.json'),
  ]);
  return { onnx, metadata, keyframes: (JSON.parse(keyframes) as { keyframes: Keyframe[] }).keyframes };
}

interface Preview { clip: MotionClip; positions: Float32Array; frames: number; frame: number; playing: boolean; snap: boolean }

class App {
  paused = false;
  scrubBack = 0;
  preview: Preview | null = null;
  pendingClip: MotionClip | null = null;
  activeStyle: string | null = null;
  referenceState: 'loading' | 'ready' | 'missing' = 'loading';
  lastTarget: [number, number] | null = null;
  keys = new Set<string>();
  steering = false;
  stepEma = 0;
  /** The core's per-step times of the last frames, for the readout's median. */
  stepTimes = new Float64Array(120);
  stepCount = 0;
  renderEma = 0;
  rgfMs = 0;
  framesDue = 0;
  lastNow = performance.now();
  readonly mahaPlot = new LivePlot($('plot-maha'), ['#7c3aed'], 300, 'Mahalanobis distance to μ_k*');
  readonly goalPlot = new LivePlot($('plot-goal'), SLOT_COLOURS.slice(0, 6), 300, 'distance to goals (m)');
  readonly view2d: SkeletonView;
  readonly heights: HTMLInputElement[] = [];
  readonly controlled: HTMLInputElement[] = [];

  constructor(public studio: Studio, public model: ModelFiles, public start: Keyframe, public gpu: GpuView | null) {
    this.view2d = new SkeletonView($('view-2d'));
    this.view2d.setJoints(canonicalJointNames());
    if (gpu) {
      $('view-gpu').hidden = false;
      $('view-overlay').hidden = false;
      $('view-2d').hidden = true;
    }
  }

  get backend(): string {
    return this.gpu?.backend ?? this.view2d.backend;
  }

  get canvas(): HTMLCanvasElement {
    return this.gpu ? $('view-gpu') : $('view-2d');
  }

  seed(): bigint {
    return BigInt(Number($<HTMLInputElement>('seed').value));
  }

  // ---- controls -------------------------------------------------------------------------------------------

  buildJointControls() {
    const pose = this.studio.positions();
    const joints = canonicalJointNames();
    const defaults = [pose[2], 0.1, 0.1, pose[joints.indexOf('head') * 3 + 2], 1.0, 1.0];
    const box = $('joints');
    CONTROLLABLE.forEach((name, slot) => {
      const row = document.createElement('label');
      row.className = 'joint';
      const on = document.createElement('input');
      on.type = 'checkbox';
      on.checked = slot === 0;
      on.dataset.slot = String(slot);
      const h = document.createElement('input');
      h.type = 'range'; h.min = '0'; h.max = '2.2'; h.step = '0.01';
      h.value = defaults[slot].toFixed(2);
      h.setAttribute('aria-label', `${name} goal height`);
      const v = document.createElement('span');
      v.textContent = Number(h.value).toFixed(2);
      h.addEventListener('input', () => { v.textContent = Number(h.value).toFixed(2); });
      const dot = document.createElement('i');
      dot.style.background = SLOT_COLOURS[slot];
      row.append(on, dot, ` ${name.replace('_', ' ')} `, h, v);
      box.append(row);
      this.controlled.push(on);
      this.heights.push(h);
    });
  }

  bindSlider(id: string, digits: number, apply: () => void) {
    const input = $<HTMLInputElement>(id), out = $(`${id}-v`);
    input.addEventListener('input', () => { out.textContent = Number(input.value).toFixed(digits); apply(); });
  }

  applyFeedback() {
    this.studio.setFeedback(
      $<HTMLInputElement>('fb-on').checked, Number($<HTMLInputElement>('alpha').value), Number($<HTMLInputElement>('dgoal').value),
    );
  }

  bind() {
    this.buildJointControls();
    this.bindSlider('alpha', 3, () => this.applyFeedback());
    this.bindSlider('dgoal', 1, () => this.applyFeedback());
    this.bindSlider('k', 0, () => {});
    this.bindSlider('zscale', 2, () => this.studio.setLatentScale(Number($<HTMLInputElement>('zscale').value)));
    const applyGuidance = () => this.studio.setGuidance(
      Number($<HTMLInputElement>('guide-path').value), Number($<HTMLInputElement>('guide-pose').value),
    );
    // The sliders start at the engine's defaults.
    const [path, pose] = Array.from(this.studio.guidance());
    $<HTMLInputElement>('guide-path').value = String(path);
    $('guide-path-v').textContent = path.toFixed(1);
    $<HTMLInputElement>('guide-pose').value = String(pose);
    $('guide-pose-v').textContent = pose.toFixed(2);
    this.bindSlider('guide-path', 1, applyGuidance);
    this.bindSlider('guide-pose', 2, applyGuidance);
    this.bindSlider('seed', 0, () => {});
    this.bindSlider('ib-frames', 0, () => {});
    $('fb-on').addEventListener('change', () => this.applyFeedback());
    // The page starts at its own α (0.1, index.html), not the engine's paper default (0.01): with 0.01 the
    // shipped decoder walks stooped a little, its head 11 cm lower (models/README.md).
    this.applyFeedback();

    const pause = $<HTMLButtonElement>('pause');
    pause.addEventListener('click', () => this.setPaused(!this.paused));
    $('step').addEventListener('click', () => { this.setPaused(true); this.scrubBack = 0; this.advance(1); });
    $('restart').addEventListener('click', () => this.restart());
    $('scrub').addEventListener('input', () => {
      const s = $<HTMLInputElement>('scrub');
      this.setPaused(true);
      this.scrubBack = Number(s.max) - Number(s.value);
    });

    // Floor clicks (a short press without a drag); drags orbit the camera, the wheel zooms.
    const canvas = this.canvas;
    let down: { x: number; y: number; moved: boolean } | null = null;
    canvas.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY, moved: false }; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener('pointermove', (e) => {
      if (!down) return;
      const dx = e.clientX - down.x, dy = e.clientY - down.y;
      if (down.moved || Math.hypot(dx, dy) > 6) {
        down.moved = true;
        // Alt-drag raises or lowers the ticked joints' goals; a plain drag orbits.
        if (e.altKey) this.dragHeights(dy); else this.orbit(dx, dy, 1);
        down.x = e.clientX; down.y = e.clientY;
      }
    });
    canvas.addEventListener('pointerup', (e) => {
      const wasClick = down && !down.moved;
      down = null;
      if (!wasClick) return;
      const r = canvas.getBoundingClientRect();
      this.clickFloor(((e.clientX - r.left) * canvas.width) / r.width, ((e.clientY - r.top) * canvas.height) / r.height, e.shiftKey);
    });
    canvas.addEventListener('wheel', (e) => { e.preventDefault(); this.orbit(0, 0, e.deltaY > 0 ? 1.1 : 0.9); }, { passive: false });

    window.addEventListener('keydown', (e) => {
      if ((e.target as HTMLElement).closest('input, select, textarea')) return;
      const k = e.key.toLowerCase();
      if ('wasd'.includes(k) && k.length === 1) { this.keys.add(k); e.preventDefault(); }
      if (k === ' ') { this.setPaused(!this.paused); e.preventDefault(); }
    });
    window.addEventListener('keyup', (e) => this.keys.delete(e.key.toLowerCase()));

    const select = $<HTMLSelectElement>('keyframe');
    for (const k of this.model.keyframes) select.append(new Option(k.name, k.name));
    $('ib-go').addEventListener('click', () => this.inbetween());
    $('mode').addEventListener('change', () => this.showMode());
    this.showMode();

    $<HTMLInputElement>('file').addEventListener('change', (e) => {
      const input = e.target as HTMLInputElement;
      const f = input.files?.[0];
      if (f) void this.openBvh(f).finally(() => { input.value = ''; });
    });
    const drop = $('drop');
    drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('dragging'); });
    drop.addEventListener('dragleave', () => drop.classList.remove('dragging'));
    drop.addEventListener('drop', (e) => {
      e.preventDefault();
      drop.classList.remove('dragging');
      const f = e.dataTransfer?.files[0];
      if (f) void this.openBvh(f);
    });
    $('record').addEventListener('click', () => this.record());
    for (const id of ['trim-start', 'trim-end']) $(id).addEventListener('input', () => this.trimChanged(id));
    $('preview').addEventListener('click', () => {
      if (this.preview) this.preview.playing = !this.preview.playing;
      $('preview').textContent = this.preview?.playing ? 'Stop preview' : 'Preview';
    });
    $('fit').addEventListener('click', () => void this.fitPending());
    $('default-style').addEventListener('click', () => this.useDefault());
    $('export-lib').addEventListener('click', () => void this.exportLibrary());
    $<HTMLInputElement>('import-lib').addEventListener('change', (e) => {
      const input = e.target as HTMLInputElement;
      const f = input.files?.[0];
      if (f) void this.importLibrary(f).finally(() => { input.value = ''; });
    });
    $<HTMLInputElement>('character-file').addEventListener('change', (e) => {
      const input = e.target as HTMLInputElement;
      const f = input.files?.[0];
      if (f) void this.loadCharacter(f).finally(() => { input.value = ''; });
    });
    $('export-bvh').addEventListener('click', () => this.exportMotion('bvh'));
    $('export-glb').addEventListener('click', () => this.exportMotion('glb'));
    $('screenshot').addEventListener('click', () => this.screenshot());
    for (const id of ['pause', 'step', 'restart', 'scrub', 'record', 'export-bvh', 'export-glb', 'screenshot', 'ib-go']) {
      $<HTMLButtonElement>(id).disabled = false;
    }
  }

  dragHeights(dyPx: number) {
    this.controlled.forEach((c, slot) => {
      if (!c.checked) return;
      const h = this.heights[slot];
      h.value = String(Math.min(2.2, Math.max(0, Number(h.value) - dyPx * 0.005)));
      h.dispatchEvent(new Event('input'));
    });
    const p = this.lastTarget;
    if (p) {
      const mask = new Uint8Array(this.controlled.map((c) => (c.checked ? 1 : 0)));
      if (mask.some((m) => m)) this.studio.setClickGoals(p[0], p[1], mask, new Float32Array(this.heights.map((h) => Number(h.value))));
    }
  }

  showMode() {
    $('inbetween').hidden = $<HTMLSelectElement>('mode').value !== 'inbetween';
  }

  orbit(dx: number, dy: number, zoom: number) {
    if (this.gpu) this.gpu.orbit(dx, dy, zoom); else this.view2d.orbit(dx, dy, zoom);
  }

  setPaused(p: boolean) {
    this.paused = p;
    if (!p) this.scrubBack = 0;
    $('pause').textContent = p ? 'Play' : 'Pause';
  }

  restart() {
    this.studio.restart(new Float32Array(this.start.pose), new Float32Array(this.start.root), this.seed());
    this.studio.clearGoals();
    this.view2d.clearTrail();
    this.gpu?.clearTrail();
    this.view2d.follow(this.studio.positions(), true);
    this.mahaPlot.clear();
    this.goalPlot.clear();
    this.scrubBack = 0;
  }

  /** A click on the canvas at pixel (x, y); returns the floor point it hit. */
  clickFloor(xPx: number, yPx: number, queue: boolean): [number, number] | null {
    const p = this.gpu ? this.gpu.floorPoint(xPx, yPx) : this.view2d.floorPoint(xPx, yPx);
    if (!p) return null;
    this.lastTarget = p;
    this.scrubBack = 0;
    try {
      if (queue) {
        this.studio.queueWaypoint(p[0], p[1], 0.25);
      } else {
        const mask = new Uint8Array(this.controlled.map((c) => (c.checked ? 1 : 0)));
        if (!mask.some((m) => m)) { setStatus('Pick at least one controlled joint.', true); return p; }
        this.studio.setClickGoals(p[0], p[1], mask, new Float32Array(this.heights.map((h) => Number(h.value))));
      }
      setStatus(`${queue ? 'Waypoint' : 'Goal'} at (${p[0].toFixed(2)}, ${p[1].toFixed(2)}) m.`);
    } catch (e) {
      setStatus((e as Error).message, true);
    }
    return p;
  }

  inbetween() {
    const k = this.model.keyframes.find((f) => f.name === $<HTMLSelectElement>('keyframe').value);
    if (!k) return;
    const frames = Number($<HTMLInputElement>('ib-frames').value);
    try {
      this.studio.setInbetweenAhead(new Float32Array(k.pose), 1.0, frames);
      setStatus(`In-betweening to "${k.name}" in ${frames} frames (${(frames / FPS).toFixed(1)} s).`);
    } catch (e) {
      setStatus((e as Error).message, true);
    }
  }

  // ---- simulation loop ------------------------------------------------------------------------------------

  advance(frames: number) {
    for (let i = 0; i < frames; i++) {
      this.studio.step(1);
      this.stepEma = this.stepEma ? this.stepEma * 0.95 + this.studio.lastStepMs * 0.05 : this.studio.lastStepMs;
      this.stepTimes[this.stepCount++ % this.stepTimes.length] = this.studio.lastStepMs;
      const pose = this.studio.positions();
      this.view2d.pushTrail(pose);
      const d = this.studio.diagnostics();
      this.mahaPlot.push([d[DIAG.mahalanobis]]);
      this.goalPlot.push(d.subarray(DIAG.goalDistances, DIAG.goalDistances + 6));
    }
  }

  steer() {
    const held = this.keys.size > 0;
    if (!held) {
      if (this.steering) { this.studio.steer(0, 0, 0); this.steering = false; }
      return;
    }
    const [fx, fy] = this.gpu ? this.gpu.forwardOnFloor() : this.view2d.forwardOnFloor();
    let x = 0, y = 0;
    if (this.keys.has('w')) { x += fx; y += fy; }
    if (this.keys.has('s')) { x -= fx; y -= fy; }
    if (this.keys.has('a')) { x -= fy; y += fx; }
    if (this.keys.has('d')) { x += fy; y -= fx; }
    this.studio.steer(x, y, 1.5);
    this.steering = true;
  }

  tick(now: number) {
    const dt = Math.min(0.1, (now - this.lastNow) / 1000);
    this.lastNow = now;
    if (this.preview?.playing) {
      this.preview.frame = (this.preview.frame + dt * FPS) % this.preview.frames;
    } else if (!this.paused) {
      this.framesDue += dt * FPS;
      const n = Math.min(4, Math.floor(this.framesDue));
      this.framesDue -= n;
      if (n > 0) { this.steer(); this.advance(n); }
    }
    this.render();
  }

  currentPositions(): Float32Array {
    if (this.preview?.playing) {
      const f = Math.floor(this.preview.frame) + this.trimRange()[0];
      return this.preview.positions.subarray(f * 66, f * 66 + 66);
    }
    if (this.scrubBack > 0) {
      const p = this.studio.historyPositions(this.scrubBack);
      if (p.length) return p;
    }
    return this.studio.positions();
  }

  render() {
    const t = performance.now();
    const pose = this.currentPositions();
    const live = !this.preview?.playing && this.scrubBack === 0;
    const showIntention = $<HTMLInputElement>('show-intention').checked;
    if (this.gpu) {
      const gpu = this.gpu;
      try {
        if (this.preview?.playing) {
          gpu.drawClipFrame(this.preview.clip, Math.floor(this.preview.frame) + this.trimRange()[0], this.preview.snap);
          this.preview.snap = false;
        } else if (!live) {
          gpu.drawPositions(pose);
        } else {
          gpu.drawStudio(this.studio, false);
        }
      } catch (e) {
        setStatus(`Rendering failed: ${(e as Error).message}`, true);
      }
      drawOverlay($('view-overlay'), {
        arrows: live && showIntention ? this.studio.intentionArrows() : null,
      }, (p) => gpu.project(p));
    } else {
      this.view2d.follow(pose);
      this.view2d.draw(pose, live ? { goals: this.studio.goalMarkers(), arrows: this.studio.intentionArrows(), showIntention } : null);
    }
    const ms = performance.now() - t;
    this.renderEma = this.renderEma ? this.renderEma * 0.95 + ms * 0.05 : ms;
    this.mahaPlot.draw();
    this.goalPlot.draw();
    const s = $<HTMLInputElement>('scrub');
    s.max = String(Math.max(0, this.studio.historyLength - 1));
    if (this.scrubBack === 0) s.value = s.max;
    $('frame').textContent = this.scrubBack ? `frame ${this.studio.frame - this.scrubBack} (−${(this.scrubBack / FPS).toFixed(1)} s)` : `frame ${this.studio.frame}`;
  }

  /** Text readouts, a few times a second (the numbers are the core's; TS only formats). */
  readouts() {
    this.rgfMs = this.studio.rgfCostMs(5);
    const recent = Array.from(this.stepTimes.subarray(0, Math.min(this.stepCount, this.stepTimes.length))).sort((a, b) => a - b);
    const step = recent.length ? recent[recent.length >> 1] : 0;
    $('readout').textContent =
      `view: ${this.backend}   core: ${coreBuild}   sim step (model + RGF), median: ${step.toFixed(3)} ms   RGF search: ${this.rgfMs.toFixed(3)} ms   ` +
      `model ≈ ${Math.max(0, step - this.rgfMs).toFixed(3)} ms   render: ${this.renderEma.toFixed(2)} ms`;
    const d = this.studio.diagnostics();
    const names = [...CONTROLLABLE, 'facing'];
    const lines = ['intention token (heading frame)   mask   dist m'];
    for (let t = 0; t < 7; t++) {
      const v = d.subarray(DIAG.intention + t * 3, DIAG.intention + t * 3 + 3);
      const dist = t < 6 ? d[DIAG.goalDistances + t] : NaN;
      lines.push(`${names[t].padEnd(12)} ${[...v].map((x) => x.toFixed(3).padStart(7)).join('')}   ${d[DIAG.mask + t]}   ${Number.isFinite(dist) ? dist.toFixed(2) : '–'}`);
    }
    $('intention').textContent = lines.join('\n');
    const ref = this.referenceState === 'loading' && !this.activeStyle ? 'loading reference…'
      : this.activeStyle ? `style "${this.activeStyle}" (K = ${this.studio.referenceComponents})`
      : this.referenceState === 'missing' ? 'no default reference (rgf-walk-gmm.json missing)'
      : `default walk (K = ${this.studio.referenceComponents})`;
    const comp = d[DIAG.component];
    $('feedback-state').textContent = [
      `reference: ${ref}`,
      `feedback: ${d[DIAG.feedbackActive] ? 'ON' : 'off'}`,
      `chosen component k*: ${comp >= 0 ? comp : '–'}`,
      `Mahalanobis: ${Number.isFinite(d[DIAG.mahalanobis]) ? d[DIAG.mahalanobis].toFixed(2) : '–'}`,
      `waypoint: ${d[DIAG.waypoint]}   recovered steps: ${d[DIAG.recovered]}`,
    ].join('\n');
  }

  // ---- styles ---------------------------------------------------------------------------------------------

  /** A user's glTF character (never uploaded anywhere); a file it cannot use changes nothing. */
  async loadCharacter(file: File) {
    if (!this.gpu) { setStatus('Characters need the WebGPU or WebGL2 view, which this browser does not offer.', true); return; }
    try {
      const summary = this.gpu.loadCharacter(await readFile(file));
      setStatus(`Character "${file.name}" loaded (${summary}).`);
      this.render();
    } catch (e) {
      setStatus(`"${file.name}" was not loaded: ${(e as Error).message ?? e}`, true);
    }
  }

  async openBvh(file: File) {
    const bytes = await readFile(file);
    let clip: MotionClip;
    try {
      clip = clipFromBvh(bytes);
    } catch (e) {
      // Nothing changes: the library, the active style and any clip being trimmed stay as they were.
      setStatus(`${file.name}: ${(e as Error).message}`, true);
      return;
    }
    this.openClip(clip, file.name.replace(/\.bvh$/i, ''));
    setStatus(`${file.name}: ${clip.frameCount} frames on the canonical rig. Trim it and fit the style.`);
  }

  openClip(clip: MotionClip, name: string) {
    this.pendingClip?.free();
    this.pendingClip = clip;
    const frames = clip.frameCount;
    this.preview = { clip, positions: clip.positions(), frames, frame: 0, playing: true, snap: true };
    $('preview').textContent = 'Stop preview';
    $('trim').hidden = false;
    $('clip-info').textContent = JSON.stringify(JSON.parse(clip.info()));
    const start = $<HTMLInputElement>('trim-start'), end = $<HTMLInputElement>('trim-end');
    start.max = end.max = String(frames);
    start.value = '0';
    end.value = String(frames);
    $<HTMLInputElement>('style-name').value = name;
    this.trimChanged('trim-end');
    this.view2d.follow(this.preview.positions, true);
  }

  trimRange(): [number, number] {
    return [Number($<HTMLInputElement>('trim-start').value), Number($<HTMLInputElement>('trim-end').value)];
  }

  trimChanged(which: string) {
    const start = $<HTMLInputElement>('trim-start'), end = $<HTMLInputElement>('trim-end');
    if (Number(end.value) - Number(start.value) < 2) {
      if (which === 'trim-start') start.value = String(Math.max(0, Number(end.value) - 2));
      else end.value = String(Math.min(Number(end.max), Number(start.value) + 2));
    }
    const [a, b] = this.trimRange();
    $('trim-start-v').textContent = `${(a / FPS).toFixed(2)} s`;
    $('trim-end-v').textContent = `${(b / FPS).toFixed(2)} s (${b - a} frames)`;
    if (this.preview) { this.preview.frames = b - a; this.preview.frame = 0; }
  }

  record() {
    try {
      const clip = this.studio.recentClip(10 * FPS);
      this.openClip(clip, `recorded ${new Date().toLocaleTimeString()}`);
      setStatus(`Recorded ${clip.frameCount} frames of the live motion. Trim it and fit the style.`);
    } catch (e) {
      setStatus((e as Error).message, true);
    }
  }

  /** Fits a style on a clip with a visible progress indicator; returns the fit report. */
  async fitWithProgress(clip: MotionClip, k: number, label: string): Promise<string> {
    const box = $('fit-progress');
    box.hidden = false;
    box.querySelector('span')!.textContent = `Fitting ${label} (K = ${k}, ${clip.frameCount} frames)…`;
    // Let the indicator paint before the (synchronous, sub-second) fit runs.
    await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
    const t = performance.now();
    try {
      const report = this.studio.fitStyle(clip, 0, clip.frameCount, k, this.seed());
      box.querySelector('span')!.textContent = `Fitted ${label} in ${(performance.now() - t).toFixed(0)} ms.`;
      return report;
    } finally {
      setTimeout(() => { box.hidden = true; }, 1500);
    }
  }

  async fitPending() {
    if (!this.pendingClip) return;
    const [a, b] = this.trimRange();
    const k = Number($<HTMLInputElement>('k').value);
    const name = $<HTMLInputElement>('style-name').value.trim() || 'style';
    let segment: MotionClip | null = null;
    try {
      segment = this.pendingClip.slice(a, b);
      const report = await this.fitWithProgress(segment, k, `"${name}"`);
      const record: StyleRecord = { id: newId(), name, bvh: segment.toBvh(), frames: segment.frameCount, k, createdMs: Date.now() };
      await saveStyle(record);
      this.activeStyle = name;
      this.closePreview();
      await this.refreshStyles();
      const r = JSON.parse(report) as { components_used: number; short_clip: boolean; min_frames_per_component: number };
      const cap = r.short_clip ? `; a short clip: each component needs ${r.min_frames_per_component} frames` : '';
      setStatus(`Walking in style "${name}" (${r.components_used} of ${k} components${cap}). Saved in the style library.`);
    } catch (e) {
      setStatus(`Style fit failed: ${(e as Error).message}`, true);
    } finally {
      segment?.free();
    }
  }

  closePreview() {
    this.preview = null;
    this.pendingClip?.free();
    this.pendingClip = null;
    $('trim').hidden = true;
    this.view2d.follow(this.studio.positions(), true);
  }

  async useStyle(s: StyleRecord) {
    let clip: MotionClip | null = null;
    try {
      clip = clipFromBvh(new TextEncoder().encode(s.bvh));
      await this.fitWithProgress(clip, s.k, `"${s.name}"`);
      this.activeStyle = s.name;
      setStatus(`Walking in style "${s.name}".`);
      await this.refreshStyles();
    } catch (e) {
      setStatus(`Style "${s.name}": ${(e as Error).message}`, true);
    } finally {
      clip?.free();
    }
  }

  useDefault() {
    try {
      this.studio.useDefaultReference();
      this.activeStyle = null;
      setStatus(this.studio.hasDefaultReference ? 'Default walking reference.' : 'No default reference loaded.');
      void this.refreshStyles();
    } catch (e) {
      setStatus((e as Error).message, true);
    }
  }

  async refreshStyles() {
    const list = $('styles');
    let styles: StyleRecord[];
    try {
      styles = await listStyles();
    } catch (e) {
      list.textContent = `Style library unavailable: ${(e as Error).message}`;
      return;
    }
    list.replaceChildren(...styles.map((s) => {
      const li = document.createElement('li');
      li.dataset.name = s.name;
      li.classList.toggle('active', s.name === this.activeStyle);
      const use = document.createElement('button');
      use.textContent = 'Walk';
      use.addEventListener('click', () => void this.useStyle(s));
      const del = document.createElement('button');
      del.textContent = '✕';
      del.title = 'Delete';
      del.addEventListener('click', () => void deleteStyle(s.id).then(() => this.refreshStyles()));
      li.append(`${s.name} (${(s.frames / FPS).toFixed(1)} s, K ${s.k}) `, use, del);
      return li;
    }));
  }

  async exportLibrary() {
    download('comet-styles.json', libraryFile(await listStyles()), 'application/json');
  }

  async importLibrary(file: File) {
    try {
      const styles = parseLibraryFile(new TextDecoder().decode(await readFile(file)));
      for (const s of styles) await saveStyle(s);
      await this.refreshStyles();
      setStatus(`Imported ${styles.length} style(s).`);
    } catch (e) {
      setStatus(`${file.name}: ${(e as Error).message}`, true);
    }
  }

  // ---- export ---------------------------------------------------------------------------------------------

  exportMotion(kind: 'bvh' | 'glb') {
    let clip: MotionClip | null = null;
    try {
      clip = this.studio.recentClip(this.studio.historyLength);
      if (kind === 'bvh') download('comet-motion.bvh', clip.toBvh(), 'text/plain');
      else download('comet-motion.glb', clip.toGlb() as Uint8Array<ArrayBuffer>, 'model/gltf-binary');
      setStatus(`Exported ${clip.frameCount} frames as ${kind.toUpperCase()}.`);
    } catch (e) {
      setStatus((e as Error).message, true);
    } finally {
      clip?.free();
    }
  }

  screenshot() {
    // Draw and copy in the same task: a WebGPU or WebGL canvas keeps its pixels only until the frame is shown.
    this.render();
    const out = document.createElement('canvas');
    out.width = this.canvas.width;
    out.height = this.canvas.height;
    const ctx = out.getContext('2d')!;
    ctx.drawImage(this.canvas, 0, 0);
    if (this.gpu) ctx.drawImage($<HTMLCanvasElement>('view-overlay'), 0, 0);
    out.toBlob((b) => { if (b) download('comet-screenshot.png', b, 'image/png'); }, 'image/png');
  }

  async loadReference() {
    try {
      const text = await fetchText('/models/rgf-walk-gmm.json');
      this.studio.setDefaultReference(text);
      this.referenceState = 'ready';
    } catch (e) {
      console.warn(e);
      this.referenceState = 'missing';
    }
  }
}

declare global {
  interface Window { __comet?: unknown }
}

function installTestHook(app: App, tti: number, startup: Record<string, number>) {
  window.__comet = {
    startup,
    /** Steps `n` frames one by one; the median and 95th percentile of the core's own per-step time, ms. */
    benchmark: (n: number) => {
      const ms: number[] = [];
      for (let i = 0; i < n; i++) { app.studio.step(1); ms.push(app.studio.lastStepMs); }
      ms.sort((a, b) => a - b);
      return { medianMs: ms[Math.floor(n / 2)], p95Ms: ms[Math.floor(n * 0.95)], rgfSearchMs: app.studio.rgfCostMs(50) };
    },
    ready: true,
    tti,
    gpuBuild: hasGpuRenderer(),
    coreBuild,
    get backend() { return app.backend; },
    get referenceState() { return app.referenceState; },
    pause: () => app.setPaused(true),
    /** Back to the standing start with seed 1, no goals, camera on the character (deterministic tests). */
    reset: () => { app.setPaused(true); $<HTMLInputElement>('seed').value = '1'; app.restart(); app.render(); },
    stepFrames: (n: number) => { app.advance(n); app.render(); return Array.from(app.studio.positions().subarray(0, 3)); },
    pelvis: () => Array.from(app.studio.positions().subarray(0, 3)),
    frame: () => app.studio.frame,
    lastTarget: () => app.lastTarget,
    hasCharacter: () => app.gpu?.hasCharacter ?? null,
    diagnostics: () => Array.from(app.studio.diagnostics()),
    styles: () => Array.from(document.querySelectorAll('#styles li')).map((li) => (li as HTMLElement).dataset.name),
    activeStyle: () => app.activeStyle,
    timings: () => ({ stepMs: app.stepEma, rgfMs: app.studio.rgfCostMs(20), renderMs: app.renderEma }),
    /** Re-imports a BVH through the core; returns its frame count (throws on a bad file). */
    bvhFrames: (text: string) => { const c = clipFromBvh(new TextEncoder().encode(text)); const n = c.frameCount; c.free(); return n; },
  };
}

async function main() {
  const t0 = performance.now();
  const startup: Record<string, number> = { scriptMs: t0 };
  const mark = (name: string) => { startup[name] = performance.now(); };
  // The model downloads while the core compiles.
  const modelLoad = loadModel();
  modelLoad.catch(() => {});
  const characterLoad = fetchBytes('/character.glb').catch(() => null);
  try {
    await loadCore();
    mark('coreMs');
  } catch (e) {
    setStatus(`The motion core failed to load: ${(e as Error).message}`, true);
    return;
  }
  let model: ModelFiles;
  try {
    model = await modelLoad;
    mark('modelFetchedMs');
  } catch (e) {
    setStatus(`The model files are missing (${(e as Error).message}). Put comet.onnx, comet.json and ` +
      'rgf-walk-gmm.json in models/ and run `npm start` again (scripts/build-wasm.sh copies them to web/public/models/).', true);
    window.__comet = { ready: false, error: 'model missing' };
    return;
  }
  const start = model.keyframes.find((k) => k.name === 'standing') ?? model.keyframes[0];
  let studio: Studio;
  try {
    studio = createStudio(model, start, 1n);
  } catch (e) {
    setStatus(`The model could not be loaded: ${(e as Error).message}`, true);
    return;
  }
  mark('studioMs');
  const gpu = await createGpuView($('view-gpu'), await characterLoad);
  mark('viewMs');
  const app = new App(studio, model, start, gpu);
  app.bind();
  app.view2d.follow(studio.positions(), true);
  app.render();
  mark('firstFrameMs');
  const tti = performance.now() - t0;
  setStatus(`Ready (${app.backend}, interactive after ${tti.toFixed(0)} ms). Click the floor.`);
  installTestHook(app, performance.now(), startup);
  const loop = (now: number) => { app.tick(now); requestAnimationFrame(loop); };
  requestAnimationFrame(loop);
  setInterval(() => app.readouts(), 300);
  app.readouts();
  void app.refreshStyles();
  // The 9 MB default reference loads after the first frame is on screen.
  setTimeout(() => void app.loadReference(), 50);
}

void main();
