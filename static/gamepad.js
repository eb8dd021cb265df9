// Gamepad teleop (standard mapping): left stick drives, LB (button 4) is the deadman.

const DEADMAN_BUTTON = 4;
const AXIS_TURN = 0;
const AXIS_DRIVE = 1;
const DEADZONE = 0.1;

/** Polls navigator.getGamepads(); moves only while the deadman is held. */
export class GamepadInput {
  constructor(sender, { periodMs = 40, onStatus = () => {} } = {}) {
    this.sender = sender;
    this.onStatus = onStatus;
    this.active = false;
    // After any stop (blur, hidden tab, e-stop, link loss) the deadman must be let go first.
    this.armed = true;
    this.lastStatus = "";
    sender.addSource("gamepad", () => {
      this.active = false;
      this.armed = false;
    });
    setInterval(() => this.poll(), periodMs);
  }

  /** The first connected gamepad, or null. */
  static firstPad() {
    if (typeof navigator.getGamepads !== "function") return null;
    for (const pad of navigator.getGamepads()) if (pad && pad.connected !== false) return pad;
    return null;
  }

  poll() {
    const pad = GamepadInput.firstPad();
    const deadman = Boolean(pad && !document.hidden && pad.buttons[DEADMAN_BUTTON]?.pressed);
    this.report(pad, deadman);
    if (!deadman) {
      this.armed = true;
      if (this.active) {
        this.active = false;
        this.sender.setIntent("gamepad", null);
      }
      return;
    }
    if (!this.armed) return;
    const shape = (v) => {
      const value = Number.isFinite(v) ? v : 0;
      if (Math.abs(value) < DEADZONE) return 0;
      return (Math.sign(value) * (Math.abs(value) - DEADZONE)) / (1 - DEADZONE);
    };
    this.active = true;
    this.sender.setIntent("gamepad", {
      linear: -shape(pad.axes[AXIS_DRIVE] ?? 0),
      angular: -shape(pad.axes[AXIS_TURN] ?? 0),
    });
  }

  /** Tell the page what the gamepad is doing (only when that changes). */
  report(pad, deadman) {
    let status = "no gamepad";
    if (pad) status = deadman ? (this.armed ? "driving (LB held)" : "let go of LB") : "hold LB";
    if (status !== this.lastStatus) {
      this.lastStatus = status;
      this.onStatus(status);
    }
  }
}
