// What the page downloads: the model (decoder, metadata, keyframes), the optional character, and the default
// walking reference, from beside the page. Every URL is relative to the page, so the built folder works under
// any path of any static host (a project page, a CDN folder).
import type { Keyframe, ModelFiles, Studio } from '../core';
import type { ReferenceState } from './session';

const MODEL_URL = 'models/comet.onnx';
const METADATA_URL = 'models/comet.json';
const KEYFRAMES_URL = 'models/keyframes.json';
const REFERENCE_URL = 'models/rgf-walk-gmm.json';
const CHARACTER_URL = 'character.glb';

export async function fetchBytes(url: string): Promise<Uint8Array> {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return new Uint8Array(await r.arrayBuffer());
}

export async function fetchText(url: string): Promise<string> {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return r.text();
}

export async function loadModel(): Promise<ModelFiles> {
  const [onnx, metadata, keyframes] = await Promise.all([fetchBytes(MODEL_URL), fetchText(METADATA_URL), fetchText(KEYFRAMES_URL)]);
  return { onnx, metadata, keyframes: (JSON.parse(keyframes) as { keyframes: Keyframe[] }).keyframes };
}

/** The shipped skinned character, or null where there is none. */
export function loadCharacterGlb(): Promise<Uint8Array | null> {
  return fetchBytes(CHARACTER_URL).catch(() => null);
}

/** Hands the default walking reference (a fitted mixture, JSON) to the core; says whether it came. */
export async function loadReference(studio: Studio): Promise<ReferenceState> {
  try {
    studio.setDefaultReference(await fetchText(REFERENCE_URL));
    return 'ready';
  } catch (e) {
    console.warn(e);
    return 'missing';
  }
}
