// The style library panel: fitting the trimmed clip as a style (saved in the library), walking in a saved
// style or the default reference, deleting, and the library's export and import as one file.
import { clipFromBvh, type MotionClip } from '../core';
import { framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import type { ClipPreview } from './clip-preview';
import { byId, errorMessage, onFilePicked, setStatus } from './dom';
import { download, readFile } from './files';
import { deleteStyle, libraryFile, listStyles, newId, parseLibraryFile, saveStyle, type StyleRecord } from './styles';

/** How long "Fitted … in N ms" stays up, ms. */
const FIT_MESSAGE_MS = 1500;
const LIBRARY_FILE_NAME = 'comet-styles.json';

/** What the core reports after fitting a style (the subset shown here). */
interface FitReport { components_used: number; short_clip: boolean; min_frames_per_component: number }

export class StyleLibrary {
  /** `seed`: the latent seed of the fit; `components`: the K the fit asks for. */
  constructor(
    private readonly session: Session, private readonly preview: ClipPreview,
    private readonly seed: () => bigint, private readonly components: () => number,
  ) {
    byId('fit').addEventListener('click', () => void this.fitPending());
    byId('default-style').addEventListener('click', () => this.useDefault());
    byId('export-lib').addEventListener('click', () => void this.exportLibrary());
    onFilePicked('import-lib', (f) => this.importLibrary(f));
  }

  /** Redraws the list from the library, marking the active style. */
  async refresh() {
    const list = byId('styles');
    let styles: StyleRecord[];
    try {
      styles = await listStyles();
    } catch (e) {
      list.textContent = `Style library unavailable: ${errorMessage(e)}`;
      return;
    }
    list.replaceChildren(...styles.map((s) => {
      const li = document.createElement('li');
      li.dataset.name = s.name;
      li.classList.toggle('active', s.name === this.session.activeStyle);
      const use = document.createElement('button');
      use.textContent = 'Walk';
      use.addEventListener('click', () => void this.useStyle(s));
      const del = document.createElement('button');
      del.textContent = '✕';
      del.title = 'Delete';
      del.addEventListener('click', () => void deleteStyle(s.id).then(() => this.refresh()));
      li.append(`${s.name} (${framesToSecs(s.frames).toFixed(1)} s, K ${s.k}) `, use, del);
      return li;
    }));
  }

  /** Fits a style on a clip with a visible progress indicator; returns the fit report (JSON). */
  private async fitWithProgress(clip: MotionClip, k: number, label: string): Promise<string> {
    const box = byId('fit-progress');
    box.hidden = false;
    box.querySelector('span')!.textContent = `Fitting ${label} (K = ${k}, ${clip.frameCount} frames)…`;
    // Let the indicator paint before the (synchronous, sub-second) fit runs.
    await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
    const startMs = performance.now();
    try {
      const report = this.session.studio.fitStyle(clip, 0, clip.frameCount, k, this.seed());
      box.querySelector('span')!.textContent = `Fitted ${label} in ${(performance.now() - startMs).toFixed(0)} ms.`;
      return report;
    } finally {
      setTimeout(() => { box.hidden = true; }, FIT_MESSAGE_MS);
    }
  }

  /** Fits the trimmed range of the clip in the preview, saves it in the library and walks in it. */
  private async fitPending() {
    const clip = this.preview.clip;
    if (!clip) return;
    const [a, b] = this.preview.trimRange();
    const k = this.components();
    const name = byId<HTMLInputElement>('style-name').value.trim() || 'style';
    let segment: MotionClip | null = null;
    try {
      segment = clip.slice(a, b);
      const report = await this.fitWithProgress(segment, k, `"${name}"`);
      const record: StyleRecord = { id: newId(), name, bvh: segment.toBvh(), frames: segment.frameCount, k, createdMs: Date.now() };
      await saveStyle(record);
      this.session.activeStyle = name;
      this.preview.close();
      await this.refresh();
      const r = JSON.parse(report) as FitReport;
      const cap = r.short_clip ? `; a short clip: each component needs ${r.min_frames_per_component} frames` : '';
      setStatus(`Walking in style "${name}" (${r.components_used} of ${k} components${cap}). Saved in the style library.`);
    } catch (e) {
      setStatus(`Style fit failed: ${errorMessage(e)}`, true);
    } finally {
      segment?.free();
    }
  }

  private async useStyle(s: StyleRecord) {
    let clip: MotionClip | null = null;
    try {
      clip = clipFromBvh(new TextEncoder().encode(s.bvh));
      await this.fitWithProgress(clip, s.k, `"${s.name}"`);
      this.session.activeStyle = s.name;
      setStatus(`Walking in style "${s.name}".`);
      await this.refresh();
    } catch (e) {
      setStatus(`Style "${s.name}": ${errorMessage(e)}`, true);
    } finally {
      clip?.free();
    }
  }

  private useDefault() {
    const { studio } = this.session;
    try {
      studio.useDefaultReference();
      this.session.activeStyle = null;
      setStatus(studio.hasDefaultReference ? 'Default walking reference.' : 'No default reference loaded.');
      void this.refresh();
    } catch (e) {
      setStatus(errorMessage(e), true);
    }
  }

  private async exportLibrary() {
    download(LIBRARY_FILE_NAME, libraryFile(await listStyles()), 'application/json');
  }

  private async importLibrary(file: File) {
    try {
      const styles = parseLibraryFile(new TextDecoder().decode(await readFile(file)));
      for (const s of styles) await saveStyle(s);
      await this.refresh();
      setStatus(`Imported ${styles.length} style(s).`);
    } catch (e) {
      setStatus(`${file.name}: ${errorMessage(e)}`, true);
    }
  }
}
