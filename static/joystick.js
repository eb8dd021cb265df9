// On-screen joystick: pointer events (mouse, touch, pen); springs back to zero on release.

/** A round pad with a knob; up = forward, left = turn left (positive angular). */
export class JoystickInput {
  constructor(sender, pad, knob) {
    this.sender = sender;
    this.pad = pad;
    this.knob = knob;
    this.pointerId = null;
    sender.addSource("joystick", () => this.release());
    pad.addEventListener("pointerdown", (event) => this.onDown(event));
    // Chromium's pointerrawupdate is the same move without waiting for the next animation
    // frame (pointermove is aligned to frames: up to 16 ms later at 60 Hz).
    const move = "onpointerrawupdate" in window ? "pointerrawupdate" : "pointermove";
    pad.addEventListener(move, (event) => this.onMove(event));
    for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) {
      pad.addEventListener(type, (event) => this.onUp(event));
    }
    pad.addEventListener("contextmenu", (event) => event.preventDefault());
  }

  onDown(event) {
    if (this.pointerId !== null) return;
    event.preventDefault();
    this.pointerId = event.pointerId;
    this.pad.setPointerCapture(event.pointerId);
    this.pad.classList.add("active");
    this.onMove(event);
  }

  onMove(event) {
    if (event.pointerId !== this.pointerId) return;
    const rect = this.pad.getBoundingClientRect();
    const radius = (rect.width - this.knob.offsetWidth) / 2;
    let dx = event.clientX - (rect.left + rect.width / 2);
    let dy = event.clientY - (rect.top + rect.height / 2);
    const distance = Math.hypot(dx, dy);
    if (distance > radius) {
      dx *= radius / distance;
      dy *= radius / distance;
    }
    this.showKnob(dx, dy);
    const deadzone = 0.08;
    const shape = (v) => (Math.abs(v) < deadzone ? 0 : v);
    this.sender.setIntent("joystick", { linear: shape(-dy / radius), angular: shape(-dx / radius) });
  }

  onUp(event) {
    if (event.pointerId !== this.pointerId) return;
    this.release();
    this.sender.setIntent("joystick", null);
  }

  /** Spring back to the centre and forget the pointer. */
  release() {
    if (this.pointerId !== null && this.pad.hasPointerCapture(this.pointerId)) {
      const id = this.pointerId;
      this.pointerId = null;
      this.pad.releasePointerCapture(id);
    }
    this.pointerId = null;
    this.pad.classList.remove("active");
    this.showKnob(0, 0);
  }

  showKnob(dx, dy) {
    this.knob.style.transform = `translate(calc(-50% + ${dx}px), calc(-50% + ${dy}px))`;
  }
}
