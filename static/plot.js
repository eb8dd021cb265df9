// A small canvas strip chart: several series over a sliding time window, drawn by hand.
// The line breaks where samples are missing (no data for longer than gapS) and starts over
// when time jumps back (a replay seeked backwards), so it never bridges what was not seen.

/** Time series of (t seconds, value) pairs drawn on one canvas, newest at the right edge. */
export class StripChart {
  /** series: [{name, color, dashed}]; windowS: how many seconds are shown; gapS(): the time
   * between two samples (s) past which the line is broken. */
  constructor(canvas, { series, windowS = 10, unit = "", minSpan = 0.2, gapS = () => 0.5 }) {
    this.canvas = canvas;
    this.series = series.map((s) => ({ ...s, points: [] }));
    this.windowS = windowS;
    this.unit = unit;
    this.minSpan = minSpan;
    this.gapS = gapS;
    this.latestT = null;
    this.note = "";
    this.dirty = true;
    this.drawnKey = null;
    // a canvas the browser lost and gave back is blank: draw it again
    canvas.addEventListener("contextrestored", () => {
      this.drawnKey = null;
      this.dirty = true;
    });
  }

  /** Move the right edge on to time t without a sample (no data: the trace slides away),
   * with a note drawn over the chart ("" for none). */
  advanceTo(t, note) {
    if (this.latestT !== null && t > this.latestT) this.latestT = t;
    if (note !== this.note || note) this.dirty = true;
    this.note = note;
  }

  /** Add one sample per series (values in the order the series were given). */
  push(t, values) {
    if (this.latestT !== null && t < this.latestT) {
      for (const s of this.series) s.points = []; // time went back: what was drawn is gone
    }
    this.latestT = t;
    values.forEach((value, i) => {
      if (!Number.isFinite(value)) return;
      const points = this.series[i].points;
      const last = points.at(-1);
      if (last && t - last[0] > this.gapS()) points.push([t, null]); // a break, not a line
      points.push([t, value]);
      while (points.length > 0 && points[0][0] < t - this.windowS - 1) points.shift();
    });
    this.dirty = true;
  }

  /** Redraw if anything changed since the last draw. */
  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const canvas = this.canvas;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    // A still robot's flat lines look the same however far time has moved: skip the redraw
    // (and the browser's raster and composite of it).
    const key = this.stillKey(width, height);
    if (key !== null && key === this.drawnKey) return;
    this.drawnKey = key;
    const ctx = canvas.getContext("2d");
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    const w = canvas.clientWidth;
    const h = canvas.clientHeight;
    ctx.clearRect(0, 0, w, h);
    const [low, high] = this.range();
    const left = 38;
    const plotW = w - left - 4;
    const plotH = h - 8;
    const x = (t) => left + plotW * (1 - (this.latestT - t) / this.windowS);
    const y = (v) => 4 + plotH * (1 - (v - low) / (high - low));

    ctx.font = "10px system-ui, sans-serif";
    ctx.fillStyle = "#8a94a6";
    ctx.strokeStyle = "#2a3242";
    ctx.lineWidth = 1;
    for (const v of [low, (low + high) / 2, high]) {
      ctx.beginPath();
      ctx.moveTo(left, y(v));
      ctx.lineTo(left + plotW, y(v));
      ctx.stroke();
      ctx.fillText(v.toFixed(2), 2, Math.min(h - 2, Math.max(10, y(v) + 3)));
    }
    if (low < 0 && high > 0) {
      ctx.strokeStyle = "#4a5568";
      ctx.beginPath();
      ctx.moveTo(left, y(0));
      ctx.lineTo(left + plotW, y(0));
      ctx.stroke();
    }
    if (this.latestT === null) return;
    // the lines stay inside the plot: samples kept past its left edge draw nothing
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, 0, plotW, h);
    ctx.clip();
    for (const s of this.series) {
      ctx.strokeStyle = s.color;
      ctx.lineWidth = s.dashed ? 1.5 : 2;
      ctx.setLineDash(s.dashed ? [5, 3] : []);
      ctx.beginPath();
      let pen = false;
      for (const [t, v] of s.points) {
        if (v === null) pen = false;
        else if (!pen) {
          ctx.moveTo(x(t), y(v));
          pen = true;
        } else ctx.lineTo(x(t), y(v));
      }
      ctx.stroke();
    }
    ctx.restore();
    ctx.setLineDash([]);
    if (this.note) {
      ctx.fillStyle = "#ecc94b";
      ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "right";
      ctx.fillText(this.note, w - 6, 14);
      ctx.textAlign = "start";
    }
  }

  /** A key for what the chart shows when it does not depend on time: every line flat and
   * unbroken from before the left edge to the right edge (lines are clipped to the plot).
   * Two equal keys draw the same lines (a dashed line's dashes may sit elsewhere); null when
   * time moves something on the chart. */
  stillKey(width, height) {
    const frame = `${width}x${height} ${this.note}`;
    if (this.latestT === null) return `empty ${frame}`;
    const left = this.latestT - this.windowS;
    const values = [];
    for (const s of this.series) {
      const points = s.points;
      if (points.length === 0) {
        values.push("none");
        continue;
      }
      // both ends of the line must be off the visible span, or they slide with time
      if (points[0][0] > left || points.at(-1)[0] !== this.latestT) return null;
      let value = null;
      for (let k = points.length - 1; k >= 0; k--) {
        const [t, v] = points[k];
        if (v === null || (value !== null && v !== value)) return null;
        value = v;
        if (t < left) break; // the segment entering from the left edge is the last one seen
      }
      values.push(value);
    }
    return `${values.join(",")} ${frame}`;
  }

  /** The polylines of series i as [[t, v], ...] lists: one per stretch without a gap. */
  segments(i) {
    const out = [];
    let current = null;
    for (const [t, v] of this.series[i].points) {
      if (v === null) current = null;
      else {
        if (current === null) out.push((current = []));
        current.push([t, v]);
      }
    }
    return out;
  }

  /** The value range shown: every visible sample, symmetric-ish, at least minSpan wide. */
  range() {
    let low = Infinity;
    let high = -Infinity;
    for (const s of this.series) {
      for (const [t, v] of s.points) {
        if (v === null || (this.latestT !== null && t < this.latestT - this.windowS)) continue;
        low = Math.min(low, v);
        high = Math.max(high, v);
      }
    }
    if (!Number.isFinite(low)) return [-this.minSpan / 2, this.minSpan / 2];
    const mid = (low + high) / 2;
    const half = Math.max((high - low) * 0.6, this.minSpan / 2);
    return [mid - half, mid + half];
  }
}
