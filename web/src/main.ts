// The page's entry: loads the core and the model, builds the Studio session, its view and panels, and runs the
// frame loop, whose three steps are input (held keys → steering), simulation update (fixed steps) and drawing.
import { createGpuView, createStudio, loadCore, type ModelFiles, type Studio } from './core';
import { loadCharacterGlb, loadModel, loadReference } from './app/assets';
import { startFrameLoop } from './app/frame-loop';
import { Input, type Intent } from './app/input';
import { Session } from './app/session';
import { installFailedHook, installTestHook } from './test-hook';
import { ClipPreview } from './ui/clip-preview';
import { bindCharacterPicker } from './ui/character';
import { Controls } from './ui/controls';
import { STATUS_HINT, byId, errorMessage, setStatus } from './ui/dom';
import { Export } from './ui/export';
import { JointGoals } from './ui/joint-goals';
import { READOUT_INTERVAL_MS, Readouts } from './ui/readouts';
import { StyleLibrary } from './ui/style-library';
import { Transport } from './ui/transport';
import { CharacterView, type Shown } from './ui/view';

/** The seed the page starts with (the seed slider's first value). */
const START_SEED = 1n;
const START_KEYFRAME = 'standing';
/** The default reference (9 MB) loads this long after the first frame is on screen, ms. */
const REFERENCE_DELAY_MS = 50;
/** Below this window width the panels start closed (a phone: the view first, each panel a tap away). */
const NARROW_QUERY = '(max-width: 760px)';
/** A paused view that nothing changes stops drawing after this long (a camera still easing settles first), ms:
 * an idle page then costs the main thread (and a laptop's battery) nothing. */
const SETTLE_DRAW_MS = 1000;
/** Events that may change what the view shows (clicks, drags, keys, panel inputs, the window's size). */
const VIEW_EVENTS = ['pointerdown', 'pointermove', 'pointerup', 'wheel', 'keydown', 'keyup', 'input', 'change', 'click', 'resize'];
/** Buttons that stay disabled until the page is wired. */
const WIRED_BUTTONS = ['pause', 'step', 'restart', 'scrub', 'record', 'export-bvh', 'export-glb', 'screenshot', 'ib-go'];

async function main() {
  if (window.matchMedia(NARROW_QUERY).matches) for (const d of document.querySelectorAll('aside details')) (d as HTMLDetailsElement).open = false;
  const startup: Record<string, number> = { scriptMs: performance.now() };
  const mark = (stage: string) => { startup[stage] = performance.now(); };
  // The model downloads while the core compiles.
  const modelLoad = loadModel();
  modelLoad.catch(() => {});
  const characterLoad = loadCharacterGlb();
  try {
    await loadCore();
    mark('coreMs');
  } catch (e) {
    setStatus(`The motion core failed to load: ${errorMessage(e)}`, true);
    return;
  }
  let model: ModelFiles;
  try {
    model = await modelLoad;
    mark('modelFetchedMs');
  } catch (e) {
    setStatus(`The model files are missing (${errorMessage(e)}). Put comet.onnx, comet.json and ` +
      'rgf-walk-gmm.json in models/ and run `npm start` again (scripts/build-wasm.sh copies them to web/public/models/).', true);
    installFailedHook('model missing');
    return;
  }
  const start = model.keyframes.find((k) => k.name === START_KEYFRAME) ?? model.keyframes[0];
  let studio: Studio;
  try {
    studio = createStudio(model, start, START_SEED);
  } catch (e) {
    setStatus(`The model could not be loaded: ${errorMessage(e)}`, true);
    return;
  }
  mark('studioMs');
  const gpu = await createGpuView(byId('view-gpu'), await characterLoad);
  mark('viewMs');

  // The session, the view and the panels.
  const session = new Session(studio, model, start);
  const view = new CharacterView(gpu);
  const goals = new JointGoals(session);
  const controls = new Controls(session);
  const readouts = new Readouts(session, view.backend, () => view.renderEmaMs);
  const restart = () => session.restart(controls.seed());
  const transport = new Transport(session, () => session.advance(1), restart);
  const preview = new ClipPreview(session, view);
  const library = new StyleLibrary(session, preview, () => controls.seed(), () => controls.styleComponents());
  session.onStep(() => view.pushTrail(studio.positions()));
  session.onRestart(() => { view.clearTrail(); view.snapTo(studio.positions()); });

  /** What this frame shows: the playing clip preview, a frame of history, or the live character. */
  const shown = (): Shown => {
    const clip = preview.shown();
    if (clip) return clip;
    if (session.scrubBackFrames > 0) {
      // A frame the history no longer holds shows the live pose, still without the live overlays.
      const positions = studio.historyPositions(session.scrubBackFrames);
      return { kind: 'history', positions: positions.length ? positions : studio.positions().slice() };
    }
    return { kind: 'live' };
  };
  const draw = () => {
    view.draw(studio, shown(), byId<HTMLInputElement>('show-intention').checked);
    readouts.drawPlots();
    transport.draw();
  };
  new Export(session, view, draw);
  byId('trim-cancel').addEventListener('click', () => {
    preview.close();
    setStatus('Trim cancelled: the clip is closed and nothing changed.');
  });
  bindCharacterPicker(view, draw);

  // Discrete intents act when they come (a click's goal is set before the next frame).
  const input = new Input(view.canvas, (intent: Intent) => {
    switch (intent.kind) {
      case 'floor-click': {
        const p = view.floorPoint(intent.xPx, intent.yPx);
        if (p) goals.click(p, intent.queue);
        break;
      }
      case 'orbit': view.orbit(intent.dxPx, intent.dyPx, intent.zoom); break;
      case 'raise-goals': goals.raise(intent.dyPx); break;
      case 'toggle-pause': transport.setPaused(!session.paused); break;
    }
  });
  for (const id of WIRED_BUTTONS) byId<HTMLButtonElement>(id).disabled = false;

  view.snapTo(studio.positions());
  draw();
  mark('firstFrameMs');
  const ttiMs = performance.now() - startup.scriptMs;
  setStatus(`Ready (${view.backend}, interactive after ${ttiMs.toFixed(0)} ms). ${STATUS_HINT}`);
  // Drawing follows change: while the character runs or a clip plays, every frame; paused, until the view
  // has settled after the last input (or test-hook draw).
  let changedMs = performance.now();
  const changed = () => { changedMs = performance.now(); };
  for (const type of VIEW_EVENTS) window.addEventListener(type, changed, { capture: true, passive: true });
  const hookDraw = () => { changed(); draw(); };
  let drawing = true;
  const setDrawing = (on: boolean) => { drawing = on; changed(); };
  installTestHook({ session, view, setPaused: (p) => transport.setPaused(p), restart, draw: hookDraw, setDrawing }, performance.now(), startup);

  startFrameLoop({
    input: () => input.steering(() => view.forwardOnFloor()),
    update: (dtSecs, clock, steering) => {
      if (preview.playing) {
        preview.advance(dtSecs);
        session.speed.clear();
        changed();
      } else if (!session.paused) {
        const steps = clock.takeSteps(dtSecs);
        if (steps > 0) {
          session.steer(steering);
          session.advance(steps);
        }
        session.speed.record(clock.lastWallSecs, steps);
        changed();
      } else {
        session.speed.clear();
      }
    },
    draw: () => {
      if (drawing && performance.now() - changedMs < SETTLE_DRAW_MS) draw();
    },
  });
  setInterval(() => readouts.update(), READOUT_INTERVAL_MS);
  readouts.update();
  void library.refresh();
  setTimeout(() => void loadReference(studio).then((state) => { session.referenceState = state; }), REFERENCE_DELAY_MS);
}

void main();
