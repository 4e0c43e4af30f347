// The character: a user's skinned glTF (GLB) file, drawn by the wgpu view in place of the shipped one. The file
// stays in the browser; one the view cannot use changes nothing.
import { onFilePicked, setStatus } from './dom';
import { readFile } from './files';
import type { CharacterView } from './view';

/** `draw` draws the current frame (with the new character). */
export function bindCharacterPicker(view: CharacterView, draw: () => void) {
  onFilePicked('character-file', (file) => loadCharacter(view, file, draw));
}

async function loadCharacter(view: CharacterView, file: File, draw: () => void) {
  if (!view.gpu) { setStatus('Characters need the WebGPU or WebGL2 view, which this browser does not offer.', true); return; }
  try {
    const summary = view.gpu.loadCharacter(await readFile(file));
    setStatus(`Character "${file.name}" loaded (${summary}).`);
    draw();
  } catch (e) {
    setStatus(`"${file.name}" was not loaded: ${(e as Error).message ?? e}`, true);
  }
}
