// Export: the live motion's history as BVH or glTF (GLB), and a screenshot of the view. Files are made in the
// browser and downloaded; nothing is uploaded.
import type { MotionClip } from '../core';
import type { Session } from '../app/session';
import { byId, errorMessage, setStatus } from './dom';
import { download } from './files';
import type { CharacterView } from './view';

type MotionFormat = 'bvh' | 'glb';

export class Export {
  /** `draw` draws the current frame (the screenshot copies it in the same task). */
  constructor(private readonly session: Session, private readonly view: CharacterView, private readonly draw: () => void) {
    byId('export-bvh').addEventListener('click', () => this.exportMotion('bvh'));
    byId('export-glb').addEventListener('click', () => this.exportMotion('glb'));
    byId('screenshot').addEventListener('click', () => this.screenshot());
  }

  /** The whole history of the live character in one file. */
  private exportMotion(format: MotionFormat) {
    const { studio } = this.session;
    let clip: MotionClip | null = null;
    try {
      clip = studio.recentClip(studio.historyLength);
      if (format === 'bvh') download('comet-motion.bvh', clip.toBvh(), 'text/plain');
      else download('comet-motion.glb', clip.toGlb() as Uint8Array<ArrayBuffer>, 'model/gltf-binary');
      setStatus(`Exported ${clip.frameCount} frames as ${format.toUpperCase()}.`);
    } catch (e) {
      setStatus(errorMessage(e), true);
    } finally {
      clip?.free();
    }
  }

  private screenshot() {
    // Draw and copy in the same task: a WebGPU or WebGL canvas keeps its pixels only until the frame is shown.
    this.draw();
    this.view.composite().toBlob((b) => { if (b) download('comet-screenshot.png', b, 'image/png'); }, 'image/png');
  }
}
