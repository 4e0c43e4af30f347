// The one module that imports the WASM core; everything else talks to it through these types.
import init, { MotionClip, jointNames } from '../pkg/comet.js';

export type { MotionClip };

let ready: Promise<void> | null = null;

export function loadCore(): Promise<void> {
  ready ??= init().then(() => undefined);
  return ready;
}

export function canonicalJointNames(): string[] {
  return jointNames();
}

export function clipFromBvh(bytes: Uint8Array): MotionClip {
  return MotionClip.fromBvh(bytes);
}
