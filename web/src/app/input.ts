// Input turned into intents: pointer and keyboard events on the page become what the user means (a floor click,
// an orbit, goal heights raised, pause), and the held WASD keys become a walking direction each frame.

export type Intent =
  /** A short press without a drag, at canvas pixel (xPx, yPx); `queue` (shift) asks for a waypoint. */
  | { kind: 'floor-click'; xPx: number; yPx: number; queue: boolean }
  /** Orbit the camera by a drag of (dxPx, dyPx) and scale its distance by `zoom`. */
  | { kind: 'orbit'; dxPx: number; dyPx: number; zoom: number }
  /** Alt-drag: raise the ticked joints' goals by a drag of `dyPx` (down lowers them). */
  | { kind: 'raise-goals'; dyPx: number }
  | { kind: 'toggle-pause' };

/** A press that travels farther than this is a drag, not a click. */
const CLICK_SLOP_PX = 6;
/** Camera distance factor per wheel notch: away, toward. */
const WHEEL_ZOOM_OUT = 1.1;
const WHEEL_ZOOM_IN = 0.9;
const NO_ZOOM = 1;
const STEERING_KEYS = 'wasd';
const PAUSE_KEY = ' ';

export class Input {
  private readonly heldKeys = new Set<string>();

  /** Listens on `canvas` (clicks, drags, wheel) and the window (keys); `onIntent` gets each intent as it comes. */
  constructor(canvas: HTMLCanvasElement, onIntent: (intent: Intent) => void) {
    let press: { xPx: number; yPx: number; moved: boolean } | null = null;
    canvas.addEventListener('pointerdown', (e) => {
      press = { xPx: e.clientX, yPx: e.clientY, moved: false };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!press) return;
      const dxPx = e.clientX - press.xPx, dyPx = e.clientY - press.yPx;
      if (press.moved || Math.hypot(dxPx, dyPx) > CLICK_SLOP_PX) {
        press.moved = true;
        onIntent(e.altKey ? { kind: 'raise-goals', dyPx } : { kind: 'orbit', dxPx, dyPx, zoom: NO_ZOOM });
        press.xPx = e.clientX;
        press.yPx = e.clientY;
      }
    });
    canvas.addEventListener('pointerup', (e) => {
      const wasClick = press && !press.moved;
      press = null;
      if (!wasClick) return;
      // Client pixels to the canvas's own pixels (the canvas may be drawn scaled).
      const r = canvas.getBoundingClientRect();
      const xPx = ((e.clientX - r.left) * canvas.width) / r.width, yPx = ((e.clientY - r.top) * canvas.height) / r.height;
      onIntent({ kind: 'floor-click', xPx, yPx, queue: e.shiftKey });
    });
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      onIntent({ kind: 'orbit', dxPx: 0, dyPx: 0, zoom: e.deltaY > 0 ? WHEEL_ZOOM_OUT : WHEEL_ZOOM_IN });
    }, { passive: false });

    window.addEventListener('keydown', (e) => {
      // Typing in a field is not steering.
      if ((e.target as HTMLElement).closest('input, select, textarea')) return;
      const key = e.key.toLowerCase();
      if (key.length === 1 && STEERING_KEYS.includes(key)) { this.heldKeys.add(key); e.preventDefault(); }
      if (key === PAUSE_KEY) { onIntent({ kind: 'toggle-pause' }); e.preventDefault(); }
    });
    window.addEventListener('keyup', (e) => this.heldKeys.delete(e.key.toLowerCase()));
  }

  /** The world floor direction (x, y) the held WASD keys ask for, relative to the camera's forward on the floor
   * (asked for only while a key is held); (0, 0) when held keys cancel out; null when none is held. */
  steering(forwardOnFloor: () => [number, number]): [number, number] | null {
    if (this.heldKeys.size === 0) return null;
    const [fx, fy] = forwardOnFloor();
    let x = 0, y = 0;
    if (this.heldKeys.has('w')) { x += fx; y += fy; }
    if (this.heldKeys.has('s')) { x -= fx; y -= fy; }
    // The camera's left on the Z-up floor is forward turned a quarter counter-clockwise.
    if (this.heldKeys.has('a')) { x -= fy; y += fx; }
    if (this.heldKeys.has('d')) { x += fy; y -= fx; }
    return [x, y];
  }
}
