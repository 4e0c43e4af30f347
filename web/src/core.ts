// The one module that imports the WASM core; everything else talks to it through these types.
import init, * as wasm from '../pkg/comet.js';
import { MotionClip, Studio, jointNames, maxGoalDistanceM as coreMaxGoalDistanceM } from '../pkg/comet.js';
import { guarded } from './freed-handle.js';
import { hasRelaxedSimd } from './relaxed-simd.js';

export type { MotionClip, Studio };

/** Slots of the six controllable joints, in the order of every per-goal array of the core. */
export const CONTROLLABLE = ['pelvis', 'left_ankle', 'right_ankle', 'head', 'left_wrist', 'right_wrist'] as const;
export type Controllable = (typeof CONTROLLABLE)[number];

export { DIAG, DIAGNOSTICS_LEN, GOAL_SLOTS, INTENTION_TOKENS, TOKEN_DIMS } from './diagnostics-layout.js';

export interface Keyframe { name: string; pose: number[]; root: number[] }

export interface ModelFiles { onnx: Uint8Array; metadata: string; keyframes: Keyframe[] }

let ready: Promise<void> | null = null;

/** Which build of the core runs: `relaxed-simd` (fused multiply-add kernels) where the engine has it. */
export const coreBuild: 'relaxed-simd' | 'simd128' = hasRelaxedSimd() ? 'relaxed-simd' : 'simd128';

export function loadCore(): Promise<void> {
  // Both modules share one set of bindings (scripts/build-wasm.sh checks it); the default is comet_bg.wasm.
  const module_or_path = coreBuild === 'relaxed-simd' ? new URL('../pkg/comet_relaxed_bg.wasm', import.meta.url) : undefined;
  ready ??= init({ module_or_path }).then(() => wasm.installPanicHook());
  return ready;
}

/** How far from the character a click or waypoint may put a goal, metres (the core brings a farther point in). */
export function maxGoalDistanceM(): number {
  return coreMaxGoalDistanceM();
}

export function canonicalJointNames(): string[] {
  return jointNames();
}

export function clipFromBvh(bytes: Uint8Array): MotionClip {
  return guarded(MotionClip.fromBvh(bytes), 'MotionClip');
}

/** A canonical clip handed over by the style worker (`MotionClip.toBytes`), with its file report. */
export function clipFromBytes(bytes: Uint8Array, info: string): MotionClip {
  return guarded(MotionClip.fromBytes(bytes, info), 'MotionClip');
}

export function createStudio(model: ModelFiles, start: Keyframe, seed: bigint): Studio {
  return guarded(new Studio(model.onnx, model.metadata, undefined, new Float32Array(start.pose), new Float32Array(start.root), seed), 'Studio');
}

/** Whether this build of the core contains the wgpu renderer. */
export function hasGpuRenderer(): boolean {
  return 'View' in wasm;
}

/** The GPU renderer bound to a canvas (`View` in wasm/src/web.rs). */
export interface GpuView {
  readonly backend: string;
  readonly hasCharacter: boolean;
  /** Replaces the character with a skinned GLB (canonical or Mixamo joint names); throws, keeping the current
   * one, on a file it cannot use. Returns a summary ("N vertices, M triangles"). */
  loadCharacter(glb: Uint8Array): string;
  drawStudio(studio: Studio, showSkeleton: boolean): void;
  drawClipFrame(clip: MotionClip, frame: number, snap: boolean): void;
  drawPositions(positions: Float32Array): void;
  floorPoint(xPx: number, yPx: number): [number, number] | null;
  /** World xyz triples → canvas pixel pairs (NaN behind the camera). */
  project(points: Float32Array): Float32Array;
  forwardOnFloor(): [number, number];
  orbit(dxPx: number, dyPx: number, zoom: number): void;
  clearTrail(): void;
}

/** Creates the wgpu view (WebGPU, else WebGL2) on `canvas`, or returns null when the build has no renderer
 * or the browser offers neither API (the caller then uses the 2D view). */
export async function createGpuView(canvas: HTMLCanvasElement, characterGlb: Uint8Array | null): Promise<GpuView | null> {
  if (!hasGpuRenderer()) return null;
  try {
    const v = await wasm.View.create(canvas, characterGlb ?? undefined);
    return {
      backend: v.backendName(),
      get hasCharacter() { return v.hasCharacter; },
      loadCharacter: (glb) => v.loadCharacter(glb),
      drawStudio: (s, sk) => v.drawStudio(s, sk),
      drawClipFrame: (c, f, snap) => v.drawClipFrame(c, f, snap),
      drawPositions: (p) => v.drawPositions(p),
      floorPoint: (x, y) => { const p = v.floorPoint(x, y); return p.length === 2 ? [p[0], p[1]] : null; },
      project: (p) => v.project(p),
      forwardOnFloor: () => { const d = v.forwardOnFloor(); return [d[0], d[1]]; },
      orbit: (dx, dy, z) => v.orbit(dx, dy, z),
      clearTrail: () => v.clearTrail(),
    };
  } catch (e) {
    console.warn('GPU view unavailable:', e);
    return null;
  }
}
