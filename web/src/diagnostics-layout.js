// The layout of `Studio.diagnostics()`, the core's teaching numbers of the last step (written by `publish` in
// wasm/src/web.rs): which floats hold what. Plain JavaScript so that the page (TypeScript, bundled) and the
// Node test that checks it against the Rust side (tests/node/diagnostics-layout.test.mjs) share one copy.

/** Controllable joints, each with a goal slot (pelvis, ankles, head, wrists). */
export const GOAL_SLOTS = 6;
/** Intention tokens: one per goal slot, then the orientation token (desired facing). */
export const INTENTION_TOKENS = GOAL_SLOTS + 1;
/** Floats per intention token (a vector in the heading frame). */
export const TOKEN_DIMS = 3;

/** Each field's length in floats, in the order of the array. */
export const DIAGNOSTICS_FIELDS = Object.freeze({
  /** The intention tokens, token after token. */
  intention: INTENTION_TOKENS * TOKEN_DIMS,
  /** 1 where a token is active, 0 where masked. */
  mask: INTENTION_TOKENS,
  /** 1 while the feedback (RGF) pulls, else 0. */
  feedbackActive: 1,
  /** The chosen mixture component k*, −1 for none. */
  component: 1,
  /** Mahalanobis distance to μ_k*, NaN when not computed. */
  mahalanobis: 1,
  /** Metres from each controllable joint to its goal, NaN without one. */
  goalDistances: GOAL_SLOTS,
  /** Index of the current waypoint of a goal sequence. */
  waypoint: 1,
  /** Steps whose result was non-finite and were replaced by the previous pose (should stay 0). */
  recovered: 1,
  /** The share (0–1) of the onset guidance in the step: 1 just after new goals, fading to 0. */
  onsetWeight: 1,
});

/** @typedef {keyof typeof DIAGNOSTICS_FIELDS} DiagnosticsField */

/** Offset of each field, floats from the start of the array. */
export const DIAG = Object.freeze(offsets());

/** Length of the whole array, floats. */
export const DIAGNOSTICS_LEN = Object.values(DIAGNOSTICS_FIELDS).reduce((sum, len) => sum + len, 0);

/** @returns {{ [K in DiagnosticsField]: number }} */
function offsets() {
  let at = 0;
  /** @type {Record<string, number>} */
  const out = {};
  for (const [name, len] of Object.entries(DIAGNOSTICS_FIELDS)) {
    out[name] = at;
    at += len;
  }
  return /** @type {{ [K in DiagnosticsField]: number }} */ (out);
}
