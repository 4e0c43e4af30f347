// The one Studio handle: the live character in the core, the simulation steps it takes, and what the page keeps
// about it (paused, how far back the view looks, the last floor target, the active style, the step times).
import type { Keyframe, ModelFiles, Studio } from '../core';
import { SpeedMeter, smoothMs } from './clock';

/** How far ahead of the pelvis its goal sits while WASD steers, metres (renewed every step). */
export const STEER_LEAD_M = 1.5;
/** Core steps whose times the readout's median covers. */
const STEP_TIME_WINDOW = 120;

/** Where the default walking reference stands: still downloading, in the core, or not shipped. */
export type ReferenceState = 'loading' | 'ready' | 'missing';

export class Session {
  paused = false;
  /** Frames back from the live one that the view shows (0: the live frame). */
  scrubBackFrames = 0;
  /** The floor point of the last click that hit the floor, world xy metres. */
  lastTarget: [number, number] | null = null;
  /** The style library entry that drives the feedback, or null for the default reference. */
  activeStyle: string | null = null;
  referenceState: ReferenceState = 'loading';
  /** Smoothed core step time (model + RGF), ms. */
  stepEmaMs = 0;
  /** Simulated frames per wall second of the live loop (the frame loop records it while the simulation plays). */
  readonly speed = new SpeedMeter();
  private readonly recentStepMs = new Float64Array(STEP_TIME_WINDOW);
  private stepCount = 0;
  private steering = false;
  private readonly stepListeners: Array<() => void> = [];
  private readonly restartListeners: Array<() => void> = [];

  constructor(readonly studio: Studio, readonly model: ModelFiles, readonly start: Keyframe) {}

  /** `listener` runs after every simulation step (trails, plots). */
  onStep(listener: () => void) {
    this.stepListeners.push(listener);
  }

  /** `listener` runs after every restart (clearing trails and plots, re-aiming the camera). */
  onRestart(listener: () => void) {
    this.restartListeners.push(listener);
  }

  /** Runs `frames` simulation steps, one at a time. */
  advance(frames: number) {
    for (let i = 0; i < frames; i++) {
      this.studio.step(1);
      const ms = this.studio.lastStepMs;
      this.stepEmaMs = smoothMs(this.stepEmaMs, ms);
      this.recentStepMs[this.stepCount++ % this.recentStepMs.length] = ms;
      for (const listener of this.stepListeners) listener();
    }
  }

  /** Walks toward a world floor direction (from the held WASD keys); null ends steering once (clearing its goal). */
  steer(direction: [number, number] | null) {
    if (!direction) {
      if (this.steering) { this.studio.steer(0, 0, 0); this.steering = false; }
      return;
    }
    this.studio.steer(direction[0], direction[1], STEER_LEAD_M);
    this.steering = true;
  }

  /** Back to the start keyframe with `seed`, no goals, the live frame in view. */
  restart(seed: bigint) {
    this.studio.restart(new Float32Array(this.start.pose), new Float32Array(this.start.root), seed);
    this.studio.clearGoals();
    for (const listener of this.restartListeners) listener();
    this.scrubBackFrames = 0;
  }

  /** Median core step time over the last STEP_TIME_WINDOW steps, ms (0 before the first). */
  medianStepMs(): number {
    const recent = Array.from(this.recentStepMs.subarray(0, Math.min(this.stepCount, this.recentStepMs.length))).sort((a, b) => a - b);
    return recent.length ? recent[recent.length >> 1] : 0;
  }
}
