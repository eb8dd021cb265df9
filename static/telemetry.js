// Telemetry: commanded vs measured velocity strip charts and the odometry readout, marked
// stale (greyed, with its age) when no status answer has come for a while.

import { setText } from "./dom.js";
import { StripChart } from "./plot.js";

const SERIES = [
  { name: "commanded", color: "#f6ad55", dashed: true },
  { name: "measured", color: "#63b3ed" },
];

/** Age text: "0.8 s", "42 s", "3 min". */
export function formatAge(seconds) {
  if (seconds < 10) return `${seconds.toFixed(1)} s`;
  if (seconds < 120) return `${Math.round(seconds)} s`;
  return `${Math.round(seconds / 60)} min`;
}

/** Feeds odometry messages (from /ws/odometry) into two charts and five readouts. */
export class TelemetryView {
  /** find(testid) returns the element with that data-testid; staleAfterS() the age (s) past
   * which values count as stale. */
  constructor(find, { staleAfterS = () => 0.5 } = {}) {
    this.find = find;
    this.staleAfterS = staleAfterS;
    this.latest = null;
    this.receivedAt = null;
    this.heldAt = null;
    // a gap in the data is where the values would have turned stale
    this.linear = new StripChart(find("plot-linear"), { series: SERIES, unit: "m/s", gapS: staleAfterS });
    this.angular = new StripChart(find("plot-angular"), {
      series: SERIES,
      unit: "rad/s",
      minSpan: 0.5,
      gapS: staleAfterS,
    });
  }

  /** Take one odometry message (with its "command" key: the velocity last on the wire). A
   * held message (`stale: true`, no twist: the board answers no status, as in Config) moves
   * the pose readout but not the plots, and says how old the last status is. */
  push(odometry) {
    if (!odometry || !odometry.pose) return;
    const now = performance.now();
    if (odometry.stale || !odometry.twist) {
      this.latest = odometry;
      this.heldAt = now;
      return;
    }
    this.latest = odometry;
    this.heldAt = null;
    this.receivedAt = now;
    const t = Number(odometry.stamp);
    const command = odometry.command ?? {};
    this.linear.push(t, [command.linear, odometry.twist.linear]);
    this.angular.push(t, [command.angular, odometry.twist.angular]);
  }

  /** Seconds since the last status answer's values (null before the first): the server's
   * own age for a held message, else since the last fresh message reached the page. */
  ageS() {
    const held = this.latest && this.heldAt !== null && this.heldAt !== undefined;
    if (held && Number.isFinite(this.latest.age)) {
      return this.latest.age + (performance.now() - this.heldAt) / 1000;
    }
    return this.receivedAt === null ? null : (performance.now() - this.receivedAt) / 1000;
  }

  /** True when the values shown are older than the stale threshold (or the server says so). */
  isStale() {
    if (this.latest && this.latest.stale) return true;
    const age = this.ageS();
    return age !== null && age > this.staleAfterS();
  }

  /** Redraw the charts and readouts. */
  draw() {
    const odometry = this.latest;
    const age = this.ageS();
    const stale = this.isStale();
    const note = stale ? (age === null ? "no status yet" : `no data for ${formatAge(age)}`) : "";
    if (odometry) {
      const held = this.heldAt !== null && this.heldAt !== undefined;
      const now = held ? Number(odometry.stamp) + (performance.now() - this.heldAt) / 1000
        : Number(odometry.stamp) + (stale ? age : 0);
      this.linear.advanceTo(now, note);
      this.angular.advanceTo(now, note);
    }
    this.linear.draw();
    this.angular.draw();
    const card = this.find("odometry-card");
    if (card.classList.contains("stale") !== stale) card.classList.toggle("stale", stale);
    setText(this.find("odometry-age"), !stale ? ""
      : age === null ? "held — no status answer yet" : `stale — last status ${formatAge(age)} ago`);
    if (!odometry) return;
    const fmt = (v, digits) => (Number.isFinite(v) ? v.toFixed(digits) : "–");
    setText(this.find("readout-x"), fmt(odometry.pose.x, 3));
    setText(this.find("readout-y"), fmt(odometry.pose.y, 3));
    setText(this.find("readout-theta"), fmt((odometry.pose.theta * 180) / Math.PI, 1));
    setText(this.find("readout-v"), fmt(odometry.twist?.linear, 2));
    setText(this.find("readout-omega"), fmt(odometry.twist?.angular, 2));
    const board = odometry.firmware;
    if (board) {
      const deg = fmt((board.theta * 180) / Math.PI, 1);
      setText(this.find("readout-firmware"), `${fmt(board.x, 3)}, ${fmt(board.y, 3)} m, ${deg}°`);
    }
    setText(this.find("readout-gaps"), Number.isFinite(odometry.gaps) ? String(odometry.gaps) : "–");
  }
}
