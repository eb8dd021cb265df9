// Keyboard teleop: W/A/S/D or arrows drive, Shift doubles the speed, Space is the e-stop.

const FORWARD = new Set(["KeyW", "ArrowUp"]);
const BACKWARD = new Set(["KeyS", "ArrowDown"]);
const LEFT = new Set(["KeyA", "ArrowLeft"]);
const RIGHT = new Set(["KeyD", "ArrowRight"]);
const FAST = new Set(["ShiftLeft", "ShiftRight"]);
const MOTION = new Set([...FORWARD, ...BACKWARD, ...LEFT, ...RIGHT]);
// Fractions of the speed limit without / with Shift. Turning starts higher: the firmware's
// odometry ignores heading steps under 0.005 rad per 10 ms tick (about 0.5 rad/s).
const LINEAR_FRACTION = [0.5, 1];
const ANGULAR_FRACTION = [0.75, 1];

/** True when the event target is a field the user types into (keys then belong to it). */
function isTypingTarget(target) {
  if (!(target instanceof HTMLElement)) return false;
  if (target.isContentEditable || target.tagName === "TEXTAREA" || target.tagName === "SELECT") {
    return true;
  }
  if (target.tagName !== "INPUT") return false;
  return !["range", "checkbox", "radio", "button", "submit", "reset"].includes(target.type);
}

/** Tracks held keys (a set, so key repeat does not matter) and feeds the TeleopSender. */
export class KeyboardInput {
  constructor(sender, { onEmergency }) {
    this.sender = sender;
    this.onEmergency = onEmergency;
    this.held = new Set();
    sender.addSource("keyboard", () => this.held.clear());
    window.addEventListener("keydown", (event) => this.onKeyDown(event));
    window.addEventListener("keyup", (event) => this.onKeyUp(event));
  }

  onKeyDown(event) {
    if (event.code === "Space") {
      // Space is the e-stop everywhere (it must never "click" a focused Release button).
      event.preventDefault();
      if (!event.repeat) this.onEmergency();
      return;
    }
    if (isTypingTarget(event.target)) return;
    if (!MOTION.has(event.code) && !FAST.has(event.code)) return;
    event.preventDefault();
    // A repeat never (re-)adds a key: after a stop, a key must be pressed again.
    if (event.repeat || event.ctrlKey || event.altKey || event.metaKey) return;
    this.held.add(event.code);
    this.update();
  }

  onKeyUp(event) {
    // A button "clicks" on Space keyup: never let Space release the e-stop by accident.
    if (event.code === "Space") event.preventDefault();
    if (!this.held.delete(event.code)) return;
    this.update();
  }

  /** The intent of the held keys, or null when no motion key is held. */
  intent() {
    const has = (group) => [...group].some((code) => this.held.has(code));
    if (![...this.held].some((code) => MOTION.has(code))) return null;
    const fast = has(FAST) ? 1 : 0;
    const linear = (has(FORWARD) ? 1 : 0) - (has(BACKWARD) ? 1 : 0);
    const angular = (has(LEFT) ? 1 : 0) - (has(RIGHT) ? 1 : 0);
    return { linear: linear * LINEAR_FRACTION[fast], angular: angular * ANGULAR_FRACTION[fast] };
  }

  update() {
    this.sender.setIntent("keyboard", this.intent());
  }
}
