// The fixed-step clock: the simulation advances in steps of 1/SIM_FPS s whatever the display's frame rate.

/** Simulation steps per second (the model's frame rate). */
export const SIM_FPS = 30;
/** A longer gap between display frames (a background tab, a breakpoint) counts as this long, so the character
 * never leaps ahead. */
export const MAX_FRAME_DT_SECS = 0.1;
/** Steps one display frame may run; steps beyond it stay due and run on the next frames. */
export const MAX_STEPS_PER_FRAME = 4;

const MS_PER_SEC = 1000;
/** Weight of the newest sample in the smoothed frame and step times. */
const SMOOTHING_NEW = 0.05;
const SMOOTHING_KEEP = 0.95;

/** Seconds of motion in `frames` simulation steps. */
export function framesToSecs(frames: number): number {
  return frames / SIM_FPS;
}

/** An exponential moving average of a time in ms; the first sample starts it. */
export function smoothMs(averageMs: number, sampleMs: number): number {
  return averageMs ? averageMs * SMOOTHING_KEEP + sampleMs * SMOOTHING_NEW : sampleMs;
}

export class FixedStepClock {
  private lastMs: number;
  /** Real seconds since the previous display frame, uncapped (what the speed meter counts). */
  lastWallSecs = 0;
  /** Simulation steps owed to the time that has run, fractional. */
  private stepsDue = 0;

  constructor(nowMs: number) {
    this.lastMs = nowMs;
  }

  /** Seconds since the previous display frame (at most MAX_FRAME_DT_SECS). */
  frameDtSecs(nowMs: number): number {
    this.lastWallSecs = Math.max(0, (nowMs - this.lastMs) / MS_PER_SEC);
    const dtSecs = Math.min(MAX_FRAME_DT_SECS, this.lastWallSecs);
    this.lastMs = nowMs;
    return dtSecs;
  }

  /** Whole steps due after `dtSecs` more of running time, at most MAX_STEPS_PER_FRAME. */
  takeSteps(dtSecs: number): number {
    this.stepsDue += dtSecs * SIM_FPS;
    const steps = Math.min(MAX_STEPS_PER_FRAME, Math.floor(this.stepsDue));
    this.stepsDue -= steps;
    return steps;
  }
}

/** The speed meter's window: it reports over the last this many seconds of running. */
const SPEED_WINDOW_SECS = 2;
/** A gap between display frames longer than this is a hidden tab or a breakpoint, not the machine's speed:
 * it is left out of the measure. */
const SPEED_GAP_SECS = 1;
/** The meter says nothing until this much running time is in its window. */
const SPEED_MIN_SECS = 0.5;

/** Display frames the speed meter's window can hold (2 s at 240 Hz). */
const SPEED_RING_FRAMES = 512;

/** How fast the simulation really runs: simulated frames per wall second while it plays. The fixed-step clock
 * drops the time beyond MAX_FRAME_DT_SECS a display frame and runs at most MAX_STEPS_PER_FRAME steps, so on a
 * machine that cannot keep up the character moves in slow motion; this measures by how much. */
export class SpeedMeter {
  /** Wall time and steps of each display frame in the window, a ring (no allocation per frame). */
  private readonly frameWallSecs = new Float64Array(SPEED_RING_FRAMES);
  private readonly frameSteps = new Float64Array(SPEED_RING_FRAMES);
  private oldest = 0;
  private count = 0;
  private wallSecs = 0;
  private steps = 0;

  /** A display frame that lasted `wallSecs` and ran `steps` simulation steps while the simulation played. */
  record(wallSecs: number, steps: number) {
    if (!(wallSecs > 0) || wallSecs > SPEED_GAP_SECS) return;
    while (this.count > 0 && (this.count === SPEED_RING_FRAMES || this.wallSecs - this.frameWallSecs[this.oldest] >= SPEED_WINDOW_SECS)) {
      this.wallSecs -= this.frameWallSecs[this.oldest];
      this.steps -= this.frameSteps[this.oldest];
      this.oldest = (this.oldest + 1) % SPEED_RING_FRAMES;
      this.count--;
    }
    const slot = (this.oldest + this.count) % SPEED_RING_FRAMES;
    this.frameWallSecs[slot] = wallSecs;
    this.frameSteps[slot] = steps;
    this.count++;
    this.wallSecs += wallSecs;
    this.steps += steps;
  }

  /** Forgets the window (after a pause: paused time is not slow time). */
  clear() {
    this.oldest = this.count = this.wallSecs = this.steps = 0;
  }

  /** Simulated frames per wall second over the window, or NaN before SPEED_MIN_SECS of running. */
  simFps(): number {
    return this.wallSecs >= SPEED_MIN_SECS ? this.steps / this.wallSecs : NaN;
  }

  /** Simulated seconds per wall second (1: real time), or NaN before SPEED_MIN_SECS of running. */
  realTimeRatio(): number {
    return this.simFps() / SIM_FPS;
  }
}
