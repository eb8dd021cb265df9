// TeleopSender: the one code path from every input (keyboard, joystick, gamepad)
// to velocity commands on /ws/teleop.

/**
 * Sends every change of the combined input at once (press, change, release: the release is
 * the stop and never waits), and while anything is held resends it every `periodMs` as the
 * keep-alive the server's command timeout needs. Identical commands wait for the keep-alive.
 */
export class TeleopSender {
  /**
   * socket: a ReconnectingSocket on /ws/teleop; limits(): {linear, angular} maximum speeds
   * (the speed-limit slider); canDrive(): whether this page may drive now.
   */
  constructor(socket, { limits, canDrive, periodMs = 40, minGapMs = 8, onSend = () => {} }) {
    this.socket = socket;
    this.limits = limits;
    this.canDrive = canDrive;
    this.periodMs = periodMs;
    // Changes closer together than this (a 1 kHz mouse dragging the joystick) are coalesced:
    // the latest goes out minGapMs after the previous change, about one exchange on the line.
    // A stop (zero, or the last release) never waits.
    this.minGapMs = minGapMs;
    this.onSend = onSend;
    this.inputs = new Map();
    this.timer = null;
    this.lastChangeAt = -Infinity;
    this.trailing = null;
    this.sending = false;
    this.lastSent = { linear: 0, angular: 0 };
  }

  /** Register an input source; `reset()` makes it forget whatever it holds. */
  addSource(name, reset) {
    this.inputs.set(name, { intent: null, reset });
  }

  /** Set a source's intent ({linear, angular} each in [-1, 1]) or null when it holds nothing. */
  setIntent(name, intent) {
    const input = this.inputs.get(name);
    if (!input) throw new Error(`unknown teleop source ${name}`);
    input.intent = intent;
    this.update();
  }

  /** Send now if the combined command changed (or the last input let go); else nothing. */
  update() {
    if (!this.anyHeld()) {
      if (this.sending || this.timer !== null) this.tick(); // the release: zero at once
      return;
    }
    const command = this.command();
    const last = this.lastSent;
    if (this.sending && command.linear === last.linear && command.angular === last.angular) {
      return; // unchanged: the keep-alive resends it
    }
    const wait = this.lastChangeAt + this.minGapMs - performance.now();
    const stopping = command.linear === 0 && command.angular === 0;
    if (wait > 0 && this.sending && !stopping) {
      if (this.trailing === null) {
        this.trailing = setTimeout(() => {
          this.trailing = null;
          this.update();
        }, wait);
      }
      return;
    }
    this.lastChangeAt = performance.now();
    this.tick();
    if (this.anyHeld() && this.timer === null) {
      this.timer = setInterval(() => this.tick(), this.periodMs);
    }
  }

  /** True while any source holds an input. */
  anyHeld() {
    for (const input of this.inputs.values()) if (input.intent !== null) return true;
    return false;
  }

  /** The command the held inputs ask for, scaled by the speed limit (m/s, rad/s). */
  command() {
    let linear = 0;
    let angular = 0;
    for (const { intent } of this.inputs.values()) {
      if (intent === null) continue;
      linear += intent.linear;
      angular += intent.angular;
    }
    const clamp = (v) => Math.max(-1, Math.min(1, v));
    const { linear: maxLinear, angular: maxAngular } = this.limits();
    return { linear: clamp(linear) * maxLinear, angular: clamp(angular) * maxAngular };
  }

  /** Send the held command (a change, or the keep-alive), or a single zero after a release. */
  tick() {
    if (this.anyHeld()) {
      if (!this.canDrive() || !this.socket.isOpen) {
        // Never drive while not allowed; inputs must be pressed again afterwards.
        this.stop({ sendZero: this.sending });
        return;
      }
      this.send(this.command());
      this.sending = true;
      return;
    }
    this.stop({ sendZero: this.sending });
  }

  /** Stop at once: forget every held input, stop the timer, optionally send one zero. */
  stop({ sendZero = true } = {}) {
    for (const input of this.inputs.values()) {
      if (input.intent !== null) {
        input.intent = null;
        input.reset();
      }
    }
    if (this.timer !== null) {
      clearInterval(this.timer);
      this.timer = null;
    }
    clearTimeout(this.trailing);
    this.trailing = null;
    if (sendZero && this.socket.isOpen) this.send({ linear: 0, angular: 0 });
    this.sending = false;
  }

  /** Put one command on the socket and remember it. */
  send(command) {
    if (this.socket.send(command)) {
      this.lastSent = command;
      this.onSend(command);
    }
  }
}
