// Keeps the keyboard on the page: a click or drag in the 3D scene (an iframe) would otherwise
// take the focus with it, and W, A, S, D and above all Space (e-stop) would stop working.

/** Takes the focus back from the scene frame as soon as it has it (the pointer keeps dragging). */
export class SceneFocusGuard {
  /** frame: the scene's iframe; sink: a page element that can hold focus (tabindex -1). */
  constructor(frame, sink, { onChange = () => {}, checkMs = 250 } = {}) {
    this.frame = frame;
    this.sink = sink;
    this.onChange = onChange;
    this.reclaims = 0;
    // The page's window blurs when focus moves into a child frame; activeElement is then the
    // frame. A timer catches the rest (keyboard Tab into the frame).
    window.addEventListener("blur", () => setTimeout(() => this.check(), 0));
    setInterval(() => this.check(), checkMs);
  }

  /** True while key presses go to the scene instead of this page. */
  get sceneHasKeys() {
    return document.activeElement === this.frame;
  }

  /** If the scene holds the focus, bring it back to the page (and say so while it was lost). */
  check() {
    if (!this.sceneHasKeys) return;
    this.onChange(true);
    this.sink.focus({ preventScroll: true });
    if (this.sceneHasKeys) this.frame.blur();
    this.reclaims += 1;
    this.onChange(this.sceneHasKeys);
  }
}
