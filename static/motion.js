// The motion panel: the motion the server runs (POST /api/motion), its progress, and Cancel.
// Fed the `motion` summary every odometry message carries; Cancel is DELETE /api/motion.

import { setHidden, setText } from "./dom.js";

const SHOW_ENDED_MS = 8000;
const STATE_TEXT = { running: "running", done: "done", cancelled: "cancelled", failed: "failed" };

/** Shows the current motion, or the last one for a few seconds after this page saw it end
 * (a motion that had ended before the page opened is not shown). */
export class MotionPanel {
  /** find(testid) returns the element with that data-testid; callApi(method, path) → result. */
  constructor(find, callApi) {
    this.find = find;
    this.callApi = callApi;
    this.summary = null;
    this.endedAt = null;
    find("motion-cancel").addEventListener("click", () => this.cancel());
  }

  /** Take a `motion` summary (from odometry or teleop state; null: none has been started). */
  update(summary) {
    if (!summary) return;
    const first = this.summary === null;
    const changed = summary.id !== this.summary?.id || summary.state !== this.summary?.state;
    if (changed && summary.state !== "running") this.endedAt = first ? null : Date.now();
    this.summary = summary;
  }

  /** Stop showing a motion that has ended (the board was reset: it is history). */
  forgetEnded() {
    if (this.summary?.state !== "running") this.endedAt = null;
  }

  /** Redraw (called at the page's drawing rate). */
  draw() {
    const panel = this.find("motion-panel");
    const summary = this.summary;
    const running = summary?.state === "running";
    const recent = this.endedAt !== null && Date.now() - this.endedAt < SHOW_ENDED_MS;
    setHidden(panel, !summary || !(running || recent));
    if (panel.hidden) return;
    if (panel.dataset.state !== summary.state) panel.dataset.state = summary.state;
    setText(this.find("motion-kind"), summary.kind);
    setText(this.find("motion-state"), STATE_TEXT[summary.state] ?? summary.state);
    const progress = Number(summary.progress ?? 0);
    const bar = this.find("motion-progress");
    const value = Number.isFinite(progress) ? progress : 0;
    if (bar.value !== value) bar.value = value;
    setText(this.find("motion-reason"), summary.reason ?? "");
    setHidden(this.find("motion-cancel"), !running);
  }

  /** Cancel the running motion; the server sends zero at once. */
  async cancel() {
    const result = await this.callApi("DELETE", "/api/motion?by=page");
    if (result.ok && result.body) this.update(result.body);
    this.draw();
  }
}
