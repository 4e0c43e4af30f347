// The controlled joints: which of the six take a goal from a floor click, each goal's height, and the click
// or alt-drag that places them (a shift-click queues a pelvis waypoint instead).
import { CONTROLLABLE, canonicalJointNames, maxGoalDistanceM } from '../core';
import type { Session } from '../app/session';
import { byId, errorMessage, setStatus } from './dom';
import { SLOT_COLOURS } from './skeleton-view';

/** Range and resolution of the goal height sliders, metres. */
const GOAL_HEIGHT_MAX_M = 2.2;
const GOAL_HEIGHT_STEP_M = 0.01;
const GOAL_HEIGHT_DIGITS = 2;
/** Starting goal heights of the ankles and wrists, metres (the pelvis and head start at their standing height). */
const ANKLE_GOAL_HEIGHT_M = 0.1;
const WRIST_GOAL_HEIGHT_M = 1.0;
/** Goal height change per pixel of alt-drag, metres (dragging down lowers). */
const GOAL_HEIGHT_M_PER_PX = 0.005;
/** A queued waypoint counts as reached within this distance of the pelvis, metres. */
const WAYPOINT_RADIUS_M = 0.25;
/** A goal the core moved by more than this from the clicked point was brought within reach (not rounding). */
const CLAMP_REPORT_M = 0.01;
const XYZ = 3;

export class JointGoals {
  private readonly ticked: HTMLInputElement[] = [];
  private readonly heights: HTMLInputElement[] = [];

  /** One row per controllable joint (tick, colour, height slider); only the pelvis starts ticked. */
  constructor(private readonly session: Session) {
    const pose = session.studio.positions().slice(); // kept across the next call into the core
    const headZ = pose[canonicalJointNames().indexOf('head') * XYZ + 2];
    const pelvisZ = pose[2];
    const defaultsM = [pelvisZ, ANKLE_GOAL_HEIGHT_M, ANKLE_GOAL_HEIGHT_M, headZ, WRIST_GOAL_HEIGHT_M, WRIST_GOAL_HEIGHT_M];
    const box = byId('joints');
    CONTROLLABLE.forEach((name, slot) => {
      const row = document.createElement('label');
      row.className = 'joint';
      const on = document.createElement('input');
      on.type = 'checkbox';
      on.checked = slot === 0;
      on.dataset.slot = String(slot);
      const h = document.createElement('input');
      h.type = 'range'; h.min = '0'; h.max = String(GOAL_HEIGHT_MAX_M); h.step = String(GOAL_HEIGHT_STEP_M);
      h.value = defaultsM[slot].toFixed(GOAL_HEIGHT_DIGITS);
      h.setAttribute('aria-label', `${name} goal height`);
      const v = document.createElement('span');
      v.textContent = Number(h.value).toFixed(GOAL_HEIGHT_DIGITS);
      h.addEventListener('input', () => { v.textContent = Number(h.value).toFixed(GOAL_HEIGHT_DIGITS); });
      const dot = document.createElement('i');
      dot.style.background = SLOT_COLOURS[slot];
      row.append(on, dot, ` ${name.replace('_', ' ')} `, h, v);
      box.append(row);
      this.ticked.push(on);
      this.heights.push(h);
    });
  }

  /** 1 for each ticked joint, in slot order. */
  private mask(): Uint8Array {
    return new Uint8Array(this.ticked.map((c) => (c.checked ? 1 : 0)));
  }

  private heightsM(): Float32Array {
    return new Float32Array(this.heights.map((h) => Number(h.value)));
  }

  /** A click at floor point `p` (world xy): goals for the ticked joints there, or a queued pelvis waypoint. A
   * point beyond maxGoalDistanceM() of the character is brought in by the core, and the status line says so. */
  click(p: [number, number], queue: boolean) {
    const { session } = this;
    session.scrubBackFrames = 0;
    try {
      let used: Float32Array;
      if (queue) {
        used = session.studio.queueWaypoint(p[0], p[1], WAYPOINT_RADIUS_M);
      } else {
        const mask = this.mask();
        if (!mask.some((m) => m)) { setStatus('Pick at least one controlled joint.', true); return; }
        used = session.studio.setClickGoals(p[0], p[1], mask, this.heightsM());
      }
      const target: [number, number] = [used[0], used[1]];
      session.lastTarget = target;
      const what = queue ? 'Waypoint' : 'Goal';
      const at = `(${target[0].toFixed(2)}, ${target[1].toFixed(2)}) m`;
      const moved = Math.hypot(target[0] - p[0], target[1] - p[1]) > CLAMP_REPORT_M;
      setStatus(moved
        ? `That point is too far away: ${what.toLowerCase()}s stay within ${maxGoalDistanceM()} m of the character, so it is at ${at}, in the same direction.`
        : `${what} at ${at}.`);
    } catch (e) {
      setStatus(errorMessage(e), true);
    }
  }

  /** Alt-drag by `dyPx`: moves the ticked joints' goal heights, and the goals at the last target with them. */
  raise(dyPx: number) {
    this.ticked.forEach((c, slot) => {
      if (!c.checked) return;
      const h = this.heights[slot];
      h.value = String(Math.min(GOAL_HEIGHT_MAX_M, Math.max(0, Number(h.value) - dyPx * GOAL_HEIGHT_M_PER_PX)));
      h.dispatchEvent(new Event('input'));
    });
    const p = this.session.lastTarget;
    if (p) {
      const mask = this.mask();
      if (mask.some((m) => m)) this.session.studio.setClickGoals(p[0], p[1], mask, this.heightsM());
    }
  }
}
