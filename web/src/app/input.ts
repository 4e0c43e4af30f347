// Input turned into intents: pointer and keyboard events on the page become what the user means (a floor click,
// an orbit, goal heights raised, pause), and the held WASD keys become a walking direction each frame.

export type Intent =
  /** A short press or a tap without a drag, at canvas pixel (xPx, yPx); `queue` (shift) asks for a waypoint. */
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

interface Point { xPx: number; yPx: number }

export class Input {
  private readonly heldKeys = new Set<string>();

  /** Listens on `canvas` (clicks and taps, drags, two-finger gestures, wheel) and the window (keys); `onIntent`
   * gets each intent as it comes. A mouse drag or a one-finger drag orbits; two fingers orbit by their midpoint
   * and zoom by their spread; a tap is a floor click. */
  constructor(canvas: HTMLCanvasElement, onIntent: (intent: Intent) => void) {
    /** Where each pointer on the canvas is now, by pointer id. */
    const pointers = new Map<number, Point>();
    /** The gesture in progress: whether it moved beyond a click, and whether a second finger joined. */
    let gesture: { moved: boolean; multi: boolean } | null = null;
    const midpoint = (): Point => {
      let xPx = 0, yPx = 0;
      for (const p of pointers.values()) { xPx += p.xPx; yPx += p.yPx; }
      return { xPx: xPx / pointers.size, yPx: yPx / pointers.size };
    };
    const spreadPx = (): number => {
      const [a, b] = [...pointers.values()];
      return a && b ? Math.hypot(a.xPx - b.xPx, a.yPx - b.yPx) : 0;
    };
    let start: Point = { xPx: 0, yPx: 0 };
    let last: Point = { xPx: 0, yPx: 0 };
    let lastSpreadPx = 0;

    canvas.addEventListener('pointerdown', (e) => {
      pointers.set(e.pointerId, { xPx: e.clientX, yPx: e.clientY });
      canvas.setPointerCapture(e.pointerId);
      if (pointers.size === 1) gesture = { moved: false, multi: false };
      else if (gesture) gesture.multi = true;
      // The gesture's reference point moves to the new midpoint, so adding a finger does not jump the camera.
      start = last = midpoint();
      lastSpreadPx = spreadPx();
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!gesture || !pointers.has(e.pointerId)) return;
      pointers.set(e.pointerId, { xPx: e.clientX, yPx: e.clientY });
      const now = midpoint();
      if (!gesture.moved && Math.hypot(now.xPx - start.xPx, now.yPx - start.yPx) <= CLICK_SLOP_PX && !gesture.multi) return;
      gesture.moved = true;
      const dxPx = now.xPx - last.xPx, dyPx = now.yPx - last.yPx;
      const spread = spreadPx();
      // Fingers spreading apart bring the camera closer, as a pinch does in a map.
      const zoom = pointers.size >= 2 && lastSpreadPx > 0 && spread > 0 ? lastSpreadPx / spread : NO_ZOOM;
      onIntent(e.altKey && pointers.size === 1 ? { kind: 'raise-goals', dyPx } : { kind: 'orbit', dxPx, dyPx, zoom });
      last = now;
      lastSpreadPx = spread;
    });
    const release = (e: PointerEvent, cancelled: boolean) => {
      if (!pointers.delete(e.pointerId)) return;
      const wasTap = gesture && !gesture.moved && !gesture.multi && !cancelled;
      if (pointers.size > 0) { start = last = midpoint(); lastSpreadPx = spreadPx(); return; }
      gesture = null;
      if (!wasTap) return;
      // Client pixels to the canvas's own pixels (the canvas may be drawn scaled).
      const r = canvas.getBoundingClientRect();
      const xPx = ((e.clientX - r.left) * canvas.width) / r.width, yPx = ((e.clientY - r.top) * canvas.height) / r.height;
      onIntent({ kind: 'floor-click', xPx, yPx, queue: e.shiftKey });
    };
    canvas.addEventListener('pointerup', (e) => release(e, false));
    canvas.addEventListener('pointercancel', (e) => release(e, true));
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
