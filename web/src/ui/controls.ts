// The settings panel: the feedback (RGF) sliders (α, and α toward a captured style), intention and onset
// guidance, the intention gain, latent scale, seed, the style fit's K, the click mode and in-betweening toward a
// keyframe. Each slider shows its value beside it.
import { framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import { byId, errorMessage, inputNumber, setStatus } from './dom';

/** In-betweening places the keyframe this far in front of the character, metres. */
const INBETWEEN_AHEAD_M = 1.0;

/** Shows the slider's value (to `digits` decimals) beside it and calls `apply` on each change. */
function bindSlider(id: string, digits: number, apply: () => void) {
  const input = byId<HTMLInputElement>(id), out = byId(`${id}-v`);
  input.addEventListener('input', () => { out.textContent = Number(input.value).toFixed(digits); apply(); });
}

function setSlider(id: string, value: number, digits: number) {
  byId<HTMLInputElement>(id).value = String(value);
  byId(`${id}-v`).textContent = value.toFixed(digits);
}

/** A pair of guidance sliders (path, pose) set to `initial` and sending both weights on each change. */
function bindWeights(
  pathId: string, poseId: string, initial: Float32Array, apply: (path: number, pose: number) => void,
) {
  const [path, pose] = initial;
  setSlider(pathId, path, 1);
  setSlider(poseId, pose, 2);
  const send = () => apply(inputNumber(pathId), inputNumber(poseId));
  bindSlider(pathId, 1, send);
  bindSlider(poseId, 2, send);
}

export class Controls {
  constructor(private readonly session: Session) {
    const { studio } = session;
    bindSlider('alpha', 3, () => this.applyFeedback());
    setSlider('style-alpha', studio.styleAlpha(), 3);
    bindSlider('style-alpha', 3, () => studio.setStyleAlpha(inputNumber('style-alpha')));
    bindSlider('dgoal', 1, () => this.applyFeedback());
    bindSlider('k', 0, () => {});
    bindSlider('zscale', 2, () => studio.setLatentScale(inputNumber('zscale')));
    // The guidance sliders start at the engine's defaults.
    bindWeights('guide-path', 'guide-pose', studio.guidance(), (path, pose) => studio.setGuidance(path, pose));
    bindWeights('onset-path', 'onset-pose', studio.onsetGuidance(),
      (path, pose) => studio.setOnsetGuidance(path, pose));
    setSlider('intention-gain', studio.intentionGain(), 1);
    bindSlider('intention-gain', 1, () => studio.setIntentionGain(inputNumber('intention-gain')));
    bindSlider('seed', 0, () => {});
    bindSlider('ib-frames', 0, () => {});
    byId('fb-on').addEventListener('change', () => this.applyFeedback());
    byId('finish-on').addEventListener('change', () => this.session.studio.setFinishing(byId<HTMLInputElement>('finish-on').checked));
    // The engine takes the page's feedback settings (index.html: the paper's α 0.01) from the start.
    this.applyFeedback();

    const select = byId<HTMLSelectElement>('keyframe');
    for (const k of session.model.keyframes) select.append(new Option(k.name, k.name));
    byId('ib-go').addEventListener('click', () => this.inbetween());
    byId('mode').addEventListener('change', () => this.showMode());
    this.showMode();
  }

  /** The seed of the latent samples (restarts and style fits). */
  seed(): bigint {
    return BigInt(inputNumber('seed'));
  }

  /** Mixture components a style fit asks for. */
  styleComponents(): number {
    return inputNumber('k');
  }

  private applyFeedback() {
    this.session.studio.setFeedback(byId<HTMLInputElement>('fb-on').checked, inputNumber('alpha'), inputNumber('dgoal'));
  }

  private showMode() {
    byId('inbetween').hidden = byId<HTMLSelectElement>('mode').value !== 'inbetween';
  }

  private inbetween() {
    const k = this.session.model.keyframes.find((f) => f.name === byId<HTMLSelectElement>('keyframe').value);
    if (!k) return;
    const frames = inputNumber('ib-frames');
    try {
      this.session.studio.setInbetweenAhead(new Float32Array(k.pose), INBETWEEN_AHEAD_M, frames);
      setStatus(`In-betweening to "${k.name}" in ${frames} frames (${framesToSecs(frames).toFixed(1)} s).`);
    } catch (e) {
      setStatus(errorMessage(e), true);
    }
  }
}
