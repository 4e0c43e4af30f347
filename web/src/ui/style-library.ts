// The style library panel: fitting the trimmed clip as a style in the style worker (saved in the library),
// walking in a saved style or the default reference, style everywhere (near goals and standing too), deleting,
// the library's export and import as one file, and the active style restored after a reload.
import { framesToSecs } from '../app/clock';
import type { Session } from '../app/session';
import { SideBySide, type ClipPreview } from './clip-preview';
import { byId, errorMessage, onFilePicked, setStatus } from './dom';
import { download, readFile } from './files';
import type { FittedStyle } from './style-fitting';
import {
  deleteStyle, libraryFile, listStyles, newId, parseLibraryFile, readActiveStyle, readStyleEverywhere, saveStyle,
  updateStyle, writeActiveStyle, writeStyleEverywhere, type StyleRecord,
} from './styles';

/** How long "Fitted … in N ms" stays up, ms. */
const FIT_MESSAGE_MS = 1500;
const LIBRARY_FILE_NAME = 'comet-styles.json';

export class StyleLibrary {
  private readonly side: SideBySide;
  /** The record that drives the feedback now (null: the default reference). */
  private active: StyleRecord | null = null;

  /** `seed`: the latent seed of the fit; `components`: the K a fit from scratch asks for. */
  constructor(
    private readonly session: Session, private readonly preview: ClipPreview,
    private readonly seed: () => bigint, private readonly components: () => number,
  ) {
    this.side = new SideBySide(session);
    byId('fit').addEventListener('click', () => void this.fitPending());
    byId('default-style').addEventListener('click', () => this.useDefault());
    byId('export-lib').addEventListener('click', () => void this.exportLibrary());
    onFilePicked('import-lib', (f) => this.importLibrary(f));
    const everywhere = byId<HTMLInputElement>('style-everywhere');
    everywhere.checked = readStyleEverywhere();
    session.studio.setStyleEverywhere(everywhere.checked);
    everywhere.addEventListener('change', () => {
      session.studio.setStyleEverywhere(everywhere.checked);
      writeStyleEverywhere(everywhere.checked);
    });
    void this.restoreActive();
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
      li.classList.toggle('active', s.id === this.active?.id);
      const use = document.createElement('button');
      use.textContent = 'Walk';
      use.addEventListener('click', () => void this.useStyle(s));
      const del = document.createElement('button');
      del.textContent = '✕';
      del.title = 'Delete';
      del.addEventListener('click', () => void this.remove(s));
      // The K the fit kept and its mean log-likelihood per frame (older records: the K asked for).
      const fit = s.kept !== undefined
        ? `K ${s.kept} kept, log-lik ${s.logLikelihood?.toFixed(0) ?? '?'}`
        : `K ${s.k} asked`;
      li.append(`${s.name} (${framesToSecs(s.frames).toFixed(1)} s, ${fit}) `, use, del);
      if (s.explainer) li.title = s.explainer;
      return li;
    }));
  }

  /** Progress of a fit in the panel's indicator; returns the updater. */
  private progressBox(label: string) {
    const box = byId('fit-progress');
    box.hidden = false;
    const bar = box.querySelector('progress')!, text = box.querySelector('span')!;
    bar.value = 0;
    text.textContent = `Fitting ${label}…`;
    return {
      update: (stage: string, fraction: number) => { bar.value = fraction; text.textContent = `${label}: ${stage}…`; },
      done: (message: string) => {
        bar.value = 1;
        text.textContent = message;
        setTimeout(() => { box.hidden = true; }, FIT_MESSAGE_MS);
      },
      failed: () => { box.hidden = true; },
    };
  }

  /** Installs a fitted style as the reference, shows what it changed and the side-by-side preview. */
  private install(record: StyleRecord, fitted: FittedStyle) {
    this.session.studio.useStyleMixture(fitted.mixture, fitted.report.steps_per_s ?? undefined);
    this.session.activeStyle = record.name;
    this.active = record;
    writeActiveStyle(record.id);
    byId('style-explainer').textContent = fitted.report.explainer;
    this.side.show(fitted.positions, fitted.frames);
  }

  /** Fits the trimmed range of the clip in the preview, saves it in the library and walks in it. */
  private async fitPending() {
    const clip = this.preview.clip;
    if (!clip) return;
    const [a, b] = this.preview.trimRange();
    const name = byId<HTMLInputElement>('style-name').value.trim() || 'style';
    const progress = this.progressBox(`"${name}"`);
    try {
      const fitted = await this.preview.fitting.fit(clip, a, b, this.components(), this.seed(), true, progress.update);
      const r = fitted.report;
      const record: StyleRecord = {
        id: newId(), name, bvh: fitted.bvh ?? '', frames: fitted.frames, k: this.components(), createdMs: Date.now(),
        kept: r.components_kept, logLikelihood: r.log_likelihood, explainer: r.explainer,
      };
      await saveStyle(record);
      this.install(record, fitted);
      this.preview.close();
      await this.refresh();
      progress.done(`Fitted "${name}" in ${fitted.ms.toFixed(0)} ms.`);
      setStatus(`Walking in style "${name}" (${r.components_kept} components, ${r.effective_components.toFixed(1)} effective). Saved in the style library.`);
    } catch (e) {
      progress.failed();
      setStatus(`Style fit failed: ${errorMessage(e)}`, true);
    }
  }

  /** Fits a saved style again (in the worker) and walks in it. */
  private async useStyle(s: StyleRecord, quiet = false) {
    const progress = this.progressBox(`"${s.name}"`);
    try {
      const fitted = await this.preview.fitting.fitBvh(s.bvh, s.k, this.seed(), progress.update);
      const r = fitted.report;
      // Records saved before the fit reported its K keep their data; the numbers are added.
      const record = { ...s, kept: r.components_kept, logLikelihood: r.log_likelihood, explainer: r.explainer };
      await updateStyle(record);
      this.install(record, fitted);
      progress.done(`Fitted "${s.name}" in ${fitted.ms.toFixed(0)} ms.`);
      if (!quiet) setStatus(`Walking in style "${s.name}".`);
      await this.refresh();
    } catch (e) {
      progress.failed();
      setStatus(`Style "${s.name}": ${errorMessage(e)}`, true);
    }
  }

  /** After a reload: walks in the style that was active (kept by id beside the library). */
  private async restoreActive() {
    const id = readActiveStyle();
    if (!id) return;
    try {
      const s = (await listStyles()).find((x) => x.id === id);
      if (s) await this.useStyle(s, true);
      else writeActiveStyle(null);
    } catch (e) {
      setStatus(`Could not restore the active style: ${errorMessage(e)}`, true);
    }
  }

  private async remove(s: StyleRecord) {
    await deleteStyle(s.id);
    if (s.id === this.active?.id) this.useDefault();
    await this.refresh();
  }

  private useDefault() {
    const { studio } = this.session;
    try {
      studio.useDefaultReference();
      this.session.activeStyle = null;
      this.active = null;
      writeActiveStyle(null);
      this.side.hide();
      byId('style-explainer').textContent = '';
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
