// The page's elements by id, the numbers their inputs hold, and the status line under the view.

export function byId<T extends HTMLElement = HTMLElement>(id: string): T {
  return document.getElementById(id) as T;
}

/** The value of the `<input>` with this id, as a number. */
export function inputNumber(id: string): number {
  return Number(byId<HTMLInputElement>(id).value);
}

/** Shows `text` in the status line, styled as an error or not. */
export function setStatus(text: string, error = false) {
  const status = byId<HTMLParagraphElement>('status');
  status.textContent = text;
  status.classList.toggle('error', error);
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
