// Telemetry: commanded vs measured velocity strip charts and the odometry readout.

import { StripChart } from "./plot.js";

const SERIES = [
  { name: "commanded", color: "#f6ad55", dashed: true },
  { name: "measured", color: "#63b3ed" },
];

/** Feeds odometry messages (from /ws/odometry) into two charts and five readouts. */
export class TelemetryView {
  /** find(testid) returns the element with that data-testid. */
  constructor(find) {
    this.find = find;
    this.latest = null;
    this.linear = new StripChart(find("plot-linear"), { series: SERIES, unit: "m/s" });
    this.angular = new StripChart(find("plot-angular"), {
      series: SERIES,
      unit: "rad/s",
      minSpan: 0.5,
    });
  }

  /** Take one odometry message (with its "command" key: the velocity last on the wire). */
  push(odometry) {
    if (!odometry || !odometry.pose || !odometry.twist) return;
    this.latest = odometry;
    const t = Number(odometry.stamp);
    const command = odometry.command ?? {};
    this.linear.push(t, [command.linear, odometry.twist.linear]);
    this.angular.push(t, [command.angular, odometry.twist.angular]);
  }

  /** Redraw the charts and readouts. */
  draw() {
    this.linear.draw();
    this.angular.draw();
    const odometry = this.latest;
    if (!odometry) return;
    const fmt = (v, digits) => (Number.isFinite(v) ? v.toFixed(digits) : "–");
    this.find("readout-x").textContent = fmt(odometry.pose.x, 3);
    this.find("readout-y").textContent = fmt(odometry.pose.y, 3);
    this.find("readout-theta").textContent = fmt((odometry.pose.theta * 180) / Math.PI, 1);
    this.find("readout-v").textContent = fmt(odometry.twist.linear, 2);
    this.find("readout-omega").textContent = fmt(odometry.twist.angular, 2);
    const board = odometry.firmware;
    if (board) {
      const deg = fmt((board.theta * 180) / Math.PI, 1);
      this.find("readout-firmware").textContent = `${fmt(board.x, 3)}, ${fmt(board.y, 3)} m, ${deg}°`;
    }
    this.find("readout-gaps").textContent = Number.isFinite(odometry.gaps) ? String(odometry.gaps) : "–";
  }
}
