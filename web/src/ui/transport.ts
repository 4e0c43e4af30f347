// Transport: play and pause, single steps, restart, and the history scrubber with its frame label.
import { framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import { byId } from './dom';

export class Transport {
  /** `step` runs one simulation step; `restart` goes back to the start keyframe. */
  constructor(private readonly session: Session, step: () => void, restart: () => void) {
    byId('pause').addEventListener('click', () => this.setPaused(!session.paused));
    byId('step').addEventListener('click', () => { this.setPaused(true); session.scrubBackFrames = 0; step(); });
    byId('restart').addEventListener('click', restart);
    byId('scrub').addEventListener('input', () => {
      const scrub = byId<HTMLInputElement>('scrub');
      this.setPaused(true);
      session.scrubBackFrames = Number(scrub.max) - Number(scrub.value);
    });
  }

  /** Pausing keeps the frame in view; playing goes back to the live frame. */
  setPaused(paused: boolean) {
    this.session.paused = paused;
    if (!paused) this.session.scrubBackFrames = 0;
    byId('pause').textContent = paused ? 'Play' : 'Pause';
  }

  /** The scrubber's range (the history's length) and the label of the frame in view. */
  draw() {
    const { studio, scrubBackFrames } = this.session;
    const scrub = byId<HTMLInputElement>('scrub');
    scrub.max = String(Math.max(0, studio.historyLength - 1));
    if (scrubBackFrames === 0) scrub.value = scrub.max;
    byId('frame').textContent = scrubBackFrames
      ? `frame ${studio.frame - scrubBackFrames} (−${framesToSecs(scrubBackFrames).toFixed(1)} s)`
      : `frame ${studio.frame}`;
  }
}
