// The readouts: frame times, the intention tokens with their masks and goal distances, the feedback's state,
// and the two live plots (Mahalanobis distance, distance to each goal). The numbers are the core's; this
// only formats them.
import { CONTROLLABLE, DIAG, GOAL_SLOTS, INTENTION_TOKENS, TOKEN_DIMS, coreBuild } from '../core';
import { MAX_FRAME_DT_SECS, MAX_STEPS_PER_FRAME, SIM_FPS, framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import { byId } from './dom';
import { LivePlot } from './plots';
import { SLOT_COLOURS } from './skeleton-view';

/** Offsets into `Studio.finishingReport()` (wasm/src/web.rs): reach weights per goal slot, the pelvis drop, the
 * hold's shift, the bend at the waist. */
export const FINISH_LOCK = 2;
export const FINISH_REACH = 4;
const FINISH_DROP = 10;
const FINISH_SHIFT = 11;
const FINISH_LEAN = 12;

/** Simulation steps the plots span. */
const PLOT_STEPS = 300;
/** Repetitions of the RGF search the readout's cost averages over. */
const RGF_COST_REPS = 5;
/** The text readouts refresh this often, ms (a few times a second is readable; every frame is not). */
export const READOUT_INTERVAL_MS = 300;
const MAHALANOBIS_COLOUR = '#7c3aed';
const TOKEN_NAMES = [...CONTROLLABLE, 'facing'];
const NAME_WIDTH = 12;
const TOKEN_WIDTH = 7;
/** Below this real-time ratio the page says that the character moves in slow motion. */
const SLOW_MOTION_RATIO = 0.9;

/** Onset guidance for the readout: "off", or its share in the step and the weights in full. */
function onsetLine(weights: Float32Array, share: number): string {
  const [path, pose] = weights;
  if (!(path > 0 || pose > 0)) return 'off';
  return `${Number.isFinite(share) ? share.toFixed(2) : '–'} of ${path.toFixed(1)} (path) / ${pose.toFixed(2)} (pose)`;
}

/** A time in ms to three decimals under 1 ms and three significant figures above (0.042, 4.20, 42.0, 420). */
function formatMs(ms: number): string {
  if (!Number.isFinite(ms)) return '–';
  return ms >= 100 ? ms.toFixed(0) : ms >= 10 ? ms.toFixed(1) : ms >= 1 ? ms.toFixed(2) : ms.toFixed(3);
}

export class Readouts {
  private readonly mahalanobisPlot = new LivePlot(byId('plot-maha'), [MAHALANOBIS_COLOUR], PLOT_STEPS, 'Mahalanobis distance to μ_k*');
  private readonly goalPlot = new LivePlot(byId('plot-goal'), SLOT_COLOURS.slice(0, GOAL_SLOTS), PLOT_STEPS, 'distance to goals (m)');

  /** `backend`: the view's drawing API; `renderEmaMs`: its smoothed frame time. */
  constructor(private readonly session: Session, private readonly backend: string, private readonly renderEmaMs: () => number) {
    session.onStep(() => this.pushStep());
    session.onRestart(() => { this.mahalanobisPlot.clear(); this.goalPlot.clear(); });
  }

  private pushStep() {
    const d = this.session.studio.diagnostics();
    this.mahalanobisPlot.push([d[DIAG.mahalanobis]]);
    this.goalPlot.push(d.subarray(DIAG.goalDistances, DIAG.goalDistances + GOAL_SLOTS));
  }

  /** Every frame. */
  drawPlots() {
    const spanSecs = framesToSecs(PLOT_STEPS);
    this.mahalanobisPlot.draw(spanSecs);
    this.goalPlot.draw(spanSecs);
  }

  /** Every READOUT_INTERVAL_MS. */
  update() {
    const { session } = this;
    const { studio } = session;
    const rgfMs = studio.rgfCostMs(RGF_COST_REPS);
    const stepMs = session.medianStepMs();
    const simFps = session.speed.simFps();
    const ratio = session.speed.realTimeRatio();
    const running = !session.paused && Number.isFinite(ratio);
    const speed = session.paused ? 'paused'
      : running ? `${simFps.toFixed(1)} of ${SIM_FPS} frames per second, ${ratio.toFixed(2)}× real time`
      : 'measuring…';
    byId('readout').textContent = [
      `view: ${this.backend} · core: ${coreBuild}`,
      `simulation: ${speed}`,
      `step (model + RGF), median: ${formatMs(stepMs)} ms · RGF search: ${formatMs(rgfMs)} ms · render: ${formatMs(this.renderEmaMs())} ms`,
    ].join('\n');
    byId('readout').dataset.realTimeRatio = running ? ratio.toFixed(3) : '';
    const slow = byId('slow-motion');
    slow.hidden = !(running && ratio < SLOW_MOTION_RATIO);
    if (!slow.hidden) {
      slow.textContent = `Slow motion: this machine simulates ${simFps.toFixed(1)} of the ${SIM_FPS} frames a second ` +
        `(${ratio.toFixed(2)}× real time). Each display frame catches up at most ${MAX_STEPS_PER_FRAME} frames and ` +
        `${MAX_FRAME_DT_SECS * 1000} ms; the rest of the time is skipped, so the character moves slower than it would.`;
    }
    const d = studio.diagnostics();
    const gain = studio.intentionGain();
    const lines = [`intention token (heading frame)   mask   dist m${gain > 1 ? `   (offsets ×${gain.toFixed(1)})` : ''}`];
    for (let t = 0; t < INTENTION_TOKENS; t++) {
      const v = d.subarray(DIAG.intention + t * TOKEN_DIMS, DIAG.intention + (t + 1) * TOKEN_DIMS);
      const dist = t < GOAL_SLOTS ? d[DIAG.goalDistances + t] : NaN;
      lines.push(`${TOKEN_NAMES[t].padEnd(NAME_WIDTH)} ${[...v].map((x) => x.toFixed(3).padStart(TOKEN_WIDTH)).join('')}   ${d[DIAG.mask + t]}   ${Number.isFinite(dist) ? dist.toFixed(2) : '–'}`);
    }
    byId('intention').textContent = lines.join('\n');
    const ref = session.referenceState === 'loading' && !session.activeStyle ? 'loading reference…'
      : session.activeStyle ? `style "${session.activeStyle}" (K = ${studio.referenceComponents})`
      : session.referenceState === 'missing' ? 'no default reference (rgf-walk-gmm.json missing)'
      : `default walk (K = ${studio.referenceComponents})`;
    const comp = d[DIAG.component];
    byId('feedback-state').textContent = [
      `reference: ${ref}`,
      `feedback: ${d[DIAG.feedbackActive] ? 'ON' : 'off'}`,
      `chosen component k*: ${comp >= 0 ? comp : '–'}`,
      `Mahalanobis: ${Number.isFinite(d[DIAG.mahalanobis]) ? d[DIAG.mahalanobis].toFixed(2) : '–'}`,
      `waypoint: ${d[DIAG.waypoint]}   recovered steps: ${d[DIAG.recovered]}`,
      `onset guidance: ${onsetLine(studio.onsetGuidance(), d[DIAG.onsetWeight])}`,
      // A style plays the model's walk at its clip's steps per second (cadence.rs).
      `pace: ${studio.playbackRate.toFixed(2)} model frames a frame${session.activeStyle ? ' (the style\'s cadence)' : ''}`,
    ].join('\n');
    // Layout of Studio.finishingReport(): planted L/R, lock weight L/R, reach weight per goal slot, pelvis drop.
    const f = studio.finishingReport();
    const reach = TOKEN_NAMES.slice(0, GOAL_SLOTS)
      .map((name, slot) => [name, f[FINISH_REACH + slot]] as const)
      .filter(([, w]) => w > 0)
      .map(([name, w]) => `${name} ${w.toFixed(2)}`);
    byId('finish-v').textContent = !studio.finishing ? 'off: the model\'s own motion' : [
      `planted: left ${f[0] ? 'yes' : 'no'} (lock ${f[2].toFixed(2)}), right ${f[1] ? 'yes' : 'no'} (lock ${f[3].toFixed(2)})`,
      `reach IK: ${reach.length ? reach.join(', ') : '–'}`,
      `pelvis lowered: ${(f[FINISH_DROP] * 100).toFixed(1)} cm; standing hold: ${(f[FINISH_SHIFT] * 100).toFixed(1)} cm`,
      `bend at the waist: ${(f[FINISH_LEAN] * 180 / Math.PI).toFixed(0)}°`,
    ].join('\n');
  }
}
