// The frame loop: each display frame runs three separate steps in order: input, simulation update, drawing.
import { FixedStepClock } from './clock';

export interface FrameSteps<Sampled> {
  /** Samples the input that lasts over frames (held keys); discrete intents acted when their events came. */
  input(): Sampled;
  /** Advances the state by `dtSecs` of display time; `clock` says how many fixed simulation steps are due. */
  update(dtSecs: number, clock: FixedStepClock, sampled: Sampled): void;
  draw(): void;
}

export function startFrameLoop<Sampled>(steps: FrameSteps<Sampled>) {
  const clock = new FixedStepClock(performance.now());
  const frame = (nowMs: number) => {
    const dtSecs = clock.frameDtSecs(nowMs);
    const sampled = steps.input();
    steps.update(dtSecs, clock, sampled);
    steps.draw();
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
}
