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
  /** Simulation steps owed to the time that has run, fractional. */
  private stepsDue = 0;

  constructor(nowMs: number) {
    this.lastMs = nowMs;
  }

  /** Seconds since the previous display frame (at most MAX_FRAME_DT_SECS). */
  frameDtSecs(nowMs: number): number {
    const dtSecs = Math.min(MAX_FRAME_DT_SECS, (nowMs - this.lastMs) / MS_PER_SEC);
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
