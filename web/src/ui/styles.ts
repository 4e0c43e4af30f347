// The style library: named motion segments (canonical-rig BVH text) kept in IndexedDB, exported and imported
// as one JSON file; which style is active and the style-everywhere switch are kept in localStorage beside it.
// Nothing here leaves the browser.
export interface StyleRecord {
  id: string;
  name: string;
  /** The trimmed segment as canonical-rig BVH. */
  bvh: string;
  frames: number;
  /** Mixture components requested when the style was fitted (used by a fit from scratch). */
  k: number;
  createdMs: number;
  /** What the last fit kept: components, mean log-likelihood per frame, the explainer line (absent in records
   * saved before the fit reported them; filled in the next time the style is used). */
  kept?: number;
  logLikelihood?: number;
  explainer?: string;
}

const DB = 'comet-studio';
const STORE = 'styles';
const FILE_KIND = 'comet-style-library';

function open(): Promise<IDBDatabase> {
  return new Promise((resolve, reject) => {
    const req = indexedDB.open(DB, 1);
    req.onupgradeneeded = () => req.result.createObjectStore(STORE, { keyPath: 'id' });
    req.onsuccess = () => resolve(req.result);
    req.onerror = () => reject(req.error ?? new Error('IndexedDB unavailable'));
  });
}

async function run<T>(mode: IDBTransactionMode, body: (s: IDBObjectStore) => IDBRequest<T>): Promise<T> {
  const db = await open();
  try {
    return await new Promise<T>((resolve, reject) => {
      const tx = db.transaction(STORE, mode);
      const req = body(tx.objectStore(STORE));
      tx.oncomplete = () => resolve(req.result);
      tx.onerror = () => reject(tx.error ?? new Error('IndexedDB transaction failed'));
    });
  } finally {
    db.close();
  }
}

export async function listStyles(): Promise<StyleRecord[]> {
  const all = await run('readonly', (s) => s.getAll() as IDBRequest<StyleRecord[]>);
  return all.sort((a, b) => a.createdMs - b.createdMs);
}

export async function saveStyle(record: StyleRecord): Promise<void> {
  await run('readwrite', (s) => s.put(record));
}

/** Rewrites a record in place (same id): the fit's numbers after a refit. */
export async function updateStyle(record: StyleRecord): Promise<void> {
  await run('readwrite', (s) => s.put(record));
}

export async function deleteStyle(id: string): Promise<void> {
  await run('readwrite', (s) => s.delete(id));
}

export function newId(): string {
  return `${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
}

export function libraryFile(styles: StyleRecord[]): string {
  return JSON.stringify({ kind: FILE_KIND, version: 1, styles }, null, 1);
}

/** Parses an exported library file; throws with a readable message on anything else. */
export function parseLibraryFile(text: string): StyleRecord[] {
  let doc: unknown;
  try {
    doc = JSON.parse(text);
  } catch {
    throw new Error('not a style library file (invalid JSON)');
  }
  const d = doc as { kind?: unknown; styles?: unknown };
  if (d?.kind !== FILE_KIND || !Array.isArray(d.styles)) throw new Error('not a style library file');
  return d.styles.map((s: Partial<StyleRecord>, i: number) => {
    if (typeof s.name !== 'string' || typeof s.bvh !== 'string' || typeof s.frames !== 'number' || typeof s.k !== 'number') {
      throw new Error(`style ${i + 1} of the file is incomplete`);
    }
    return { id: newId(), name: s.name, bvh: s.bvh, frames: s.frames, k: s.k, createdMs: Date.now() + i };
  });
}

const ACTIVE_KEY = 'comet-studio.active-style';
const EVERYWHERE_KEY = 'comet-studio.style-everywhere';

/** The id of the style that was active, or null (also when storage is unavailable). */
export function readActiveStyle(): string | null {
  try {
    return localStorage.getItem(ACTIVE_KEY);
  } catch {
    return null;
  }
}

export function writeActiveStyle(id: string | null) {
  try {
    if (id) localStorage.setItem(ACTIVE_KEY, id);
    else localStorage.removeItem(ACTIVE_KEY);
  } catch {
    // Private mode or storage off: the style is simply not restored.
  }
}

/** Style everywhere (on unless turned off). */
export function readStyleEverywhere(): boolean {
  try {
    return localStorage.getItem(EVERYWHERE_KEY) !== 'off';
  } catch {
    return true;
  }
}

export function writeStyleEverywhere(on: boolean) {
  try {
    localStorage.setItem(EVERYWHERE_KEY, on ? 'on' : 'off');
  } catch {
    // As above: the setting lasts for this visit only.
  }
}
