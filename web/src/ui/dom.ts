// The page's elements by id, the numbers their inputs hold, and the status line under the view.

export function byId<T extends HTMLElement = HTMLElement>(id: string): T {
  return document.getElementById(id) as T;
}

/** The value of the `<input>` with this id, as a number. */
export function inputNumber(id: string): number {
  return Number(byId<HTMLInputElement>(id).value);
}

/** A message (not an error) in the status line gives way to STATUS_HINT after this long, ms: it describes what
 * just happened, and later it would describe something that no longer holds. */
const STATUS_INFO_MS = 8000;
/** What the status line says when nothing has happened lately. */
export const STATUS_HINT = 'Click or tap the floor to send the character there.';
let statusTimer: ReturnType<typeof setTimeout> | undefined;

/** Shows `text` in the status line, styled as an error or not. An error stays until the next message; any other
 * message gives way to the hint after STATUS_INFO_MS. */
export function setStatus(text: string, error = false) {
  const status = byId<HTMLParagraphElement>('status');
  status.textContent = text;
  status.classList.toggle('error', error);
  clearTimeout(statusTimer);
  statusTimer = error ? undefined : setTimeout(() => {
    status.textContent = STATUS_HINT;
    status.classList.remove('error');
  }, STATUS_INFO_MS);
}

export function errorMessage(e: unknown): string {
  return (e as Error).message;
}

/** Calls `open` with the file picked in `<input type=file id>`, then clears the input so the same file can be
 * picked again. */
export function onFilePicked(id: string, open: (file: File) => Promise<void>) {
  byId<HTMLInputElement>(id).addEventListener('change', (e) => {
    const input = e.target as HTMLInputElement;
    const file = input.files?.[0];
    if (file) void open(file).finally(() => { input.value = ''; });
  });
}
