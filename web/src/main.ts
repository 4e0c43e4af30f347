// The page: open or drop a BVH, show what was detected, play the canonical-rig motion.
import { canonicalJointNames, clipFromBvh, loadCore, type MotionClip } from './core';
import { SkeletonView } from './ui/skeleton-view';

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const status = $<HTMLParagraphElement>('status');
const info = $<HTMLPreElement>('info');
const scrub = $<HTMLInputElement>('scrub');
const play = $<HTMLButtonElement>('play');
const frameLabel = $<HTMLSpanElement>('frame');
const view = new SkeletonView($<HTMLCanvasElement>('view'));

let clip: { handle: MotionClip; positions: Float32Array; frames: number; fps: number } | null = null;
let playing = true;
let frame = 0;
let last = performance.now();

function setStatus(text: string, error = false) {
  status.textContent = text;
  status.classList.toggle('error', error);
}

async function open(file: File) {
  const bytes = new Uint8Array(await file.arrayBuffer());
  try {
    const handle = clipFromBvh(bytes);
    const next = { handle, positions: handle.positions(), frames: handle.frameCount, fps: handle.fps };
    clip?.handle.free();
    clip = next;
    frame = 0;
    info.textContent = JSON.stringify(JSON.parse(handle.info()), null, 2);
    scrub.max = String(Math.max(0, next.frames - 1));
    scrub.disabled = play.disabled = false;
    view.fit(next.positions);
    setStatus(`${file.name}: ${next.frames} frames at ${next.fps} fps on the canonical rig.`);
  } catch (e) {
    // The previous clip stays loaded: a bad file changes nothing.
    setStatus(`${file.name}: ${(e as Error).message}`, true);
  }
}

function tick(now: number) {
  if (clip) {
    if (playing) {
      frame = (frame + ((now - last) / 1000) * clip.fps) % clip.frames;
      scrub.value = String(Math.floor(frame));
    }
    const f = Math.floor(frame);
    view.draw(clip.positions.subarray(f * 66, f * 66 + 66));
    frameLabel.textContent = `${f + 1} / ${clip.frames}`;
  }
  last = now;
  requestAnimationFrame(tick);
}

async function main() {
  try {
    await loadCore();
  } catch (e) {
    setStatus(`The motion core failed to load: ${(e as Error).message}`, true);
    return;
  }
  view.setJoints(canonicalJointNames());
  setStatus('Ready: open or drop a BVH file.');
  $<HTMLInputElement>('file').addEventListener('change', (e) => {
    const f = (e.target as HTMLInputElement).files?.[0];
    if (f) void open(f);
  });
  const viewer = $<HTMLElement>('viewer');
  viewer.addEventListener('dragover', (e) => { e.preventDefault(); viewer.classList.add('dragging'); });
  viewer.addEventListener('dragleave', () => viewer.classList.remove('dragging'));
  viewer.addEventListener('drop', (e) => {
    e.preventDefault();
    viewer.classList.remove('dragging');
    const f = e.dataTransfer?.files[0];
    if (f) void open(f);
  });
  play.addEventListener('click', () => { playing = !playing; play.textContent = playing ? 'Pause' : 'Play'; });
  scrub.addEventListener('input', () => { frame = Number(scrub.value); playing = false; play.textContent = 'Play'; });
  requestAnimationFrame(tick);
}

void main();
