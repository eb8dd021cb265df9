// The calibration wizard: wheel check, UMBmark squares, tape measurements, results, apply.
// Talks only to /api/calibration (the server drives the robot); polls it while the panel is open.

import { accessToken, callApi, describeResult } from "./api.js";

const $ = (testid) => document.querySelector(`[data-testid="${testid}"]`);
const POLL_MS = 700;
const STEP_TEXT = {
  idle: "ready to start",
  driving: "the robot is driving — keep clear",
  awaiting_measurement: "measure where the robot stands, then submit",
  ready: "put the robot on the start mark (or mark where it stands), then Next run",
  run_failed: "this run failed: fix the cause, then Next run repeats it",
  done: "done",
  abandoned: "abandoned: nothing was applied",
};
const KIND_TEXT = { wheel_check: "Wheel check", squares: "UMBmark squares" };
const DIRECTION_TEXT = { cw: "clockwise", ccw: "counter-clockwise", straight: "straight" };
const fmt = (v, digits = 4) => (v === null || v === undefined ? "–" : Number(v).toFixed(digits));

let last = null;

function say(text) {
  $("cal-message").textContent = text;
}

async function call(method, path, body) {
  const result = await callApi(method, path, body);
  if (!result.ok) say(describeResult(result));
  else if (result.body && result.body.state) show(result.body);
  return result;
}

function numberOf(testid) {
  return Number($(testid).value);
}

/** Draw the CW and CCW error clusters and their centres (metres, start frame, x up). */
function drawClusters(state) {
  const svg = $("cal-clusters");
  const errors = state.runs.filter((r) => r.error).map((r) => ({ ...r.error, dir: r.direction }));
  const result = state.result;
  const centres = result ? [{ ...result.cw_center, dir: "cw", c: true },
    { ...result.ccw_center, dir: "ccw", c: true }] : [];
  const all = [...errors, ...centres];
  const span = Math.max(0.01, ...all.map((p) => Math.max(Math.abs(p.x), Math.abs(p.y)))) * 1.2;
  const at = (p) => [50 - (p.y / span) * 45, 50 - (p.x / span) * 45]; // y left, x up
  const dots = all.map((p) => {
    const [cx, cy] = at(p);
    const colour = p.dir === "cw" ? "#e07b39" : "#3fa7d6";
    return p.c ? `<circle cx="${cx}" cy="${cy}" r="3.5" fill="none" stroke="${colour}" stroke-width="1.5"/>`
      : `<circle cx="${cx}" cy="${cy}" r="1.8" fill="${colour}"/>`;
  });
  svg.innerHTML = `<line x1="5" y1="50" x2="95" y2="50" stroke="#555"/><line x1="50" y1="5" x2="50" y2="95" stroke="#555"/>` +
    `<text x="52" y="10" fill="#888" font-size="6">x ±${span.toFixed(3)} m</text>${dots.join("")}`;
}

function show(state) {
  last = state;
  const busy = ["driving", "awaiting_measurement", "ready", "run_failed"].includes(state.state);
  const kind = KIND_TEXT[state.kind] ?? "Calibration";
  $("cal-step").textContent = `${kind}: ${STEP_TEXT[state.state] ?? state.state.replaceAll("_", " ")}` +
    (state.reason ? ` (${state.reason})` : "");
  const run = state.runs.find((r) => r.index === state.current);
  $("cal-run").textContent = run ? `Run ${run.index + 1} of ${state.runs.length} ` +
    `(${DIRECTION_TEXT[run.direction] ?? run.direction})` : "";
  $("cal-measure-form").hidden = state.state !== "awaiting_measurement";
  if (run && run.odometry) {
    $("cal-odometry").textContent = `odometry says x ${fmt(run.odometry.x, 3)}, y ${fmt(run.odometry.y, 3)} m`;
  }
  $("cal-next").hidden = !["ready", "run_failed"].includes(state.state);
  $("cal-abandon").hidden = !busy;
  $("cal-start-wheel").disabled = busy;
  $("cal-start-squares").disabled = busy;
  const wheel = state.wheel_check;
  $("cal-wheel").textContent = wheel ? `Wheel check: ${wheel.advice} (left ${fmt(wheel.left.ratio, 3)}×, ` +
    `right ${fmt(wheel.right.ratio, 3)}× their settings)` : "";
  const result = state.result;
  $("cal-result").hidden = !result;
  if (result) {
    $("cal-emax").textContent = `${fmt(result.e_max_syst)} m`;
    $("cal-figures").textContent = `α ${fmt(result.alpha, 5)} rad · β ${fmt(result.beta, 5)} rad · ` +
      `R ${result.radius === null ? "∞" : fmt(result.radius, 1)} m · E_d ${fmt(result.e_d, 5)} · E_b ${fmt(result.e_b, 5)}`;
    const b = result.before, c = result.corrected;
    $("cal-geometry").textContent = `baseline ${fmt(b.baseline)} → ${fmt(c.baseline)} m · ` +
      `left wheel ${fmt(b.circumference_left)} → ${fmt(c.circumference_left)} m · ` +
      `right wheel ${fmt(b.circumference_right)} → ${fmt(c.circumference_right)} m`;
  }
  const history = state.history;
  $("cal-history").textContent = history.length > 1
    ? `E_max,syst before ${fmt(history.at(-2).e_max_syst)} m, after ${fmt(history.at(-1).e_max_syst)} m ` +
      `(${(history.at(-1).e_max_syst / history.at(-2).e_max_syst).toFixed(3)} of before)` : "";
  $("cal-apply").disabled = !(state.kind === "squares" && state.state === "done" && result &&
    !history.at(-1)?.applied);
  const applied = state.applied;
  $("cal-applied").textContent = applied ? (applied.board_has_it ? "The board has the new geometry."
    : `Applied in the server${applied.written ? ` and written to ${applied.written}` : ""}. ${applied.note}`) : "";
  drawClusters(state);
}

async function download() {
  const headers = {};
  const token = accessToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  const response = await fetch("/api/calibration/profile.toml", { headers, cache: "no-store" });
  if (!response.ok) return say(`profile: HTTP ${response.status}`);
  const link = document.createElement("a");
  link.href = URL.createObjectURL(new Blob([await response.text()], { type: "application/toml" }));
  link.download = "p3dx-profile.toml";
  link.click();
  URL.revokeObjectURL(link.href);
}

async function poll() {
  const panel = $("calibration");
  const busy = last && ["driving", "awaiting_measurement"].includes(last.state);
  if (panel && (panel.open || busy)) {
    const result = await callApi("GET", "/api/calibration");
    if (result.ok) show(result.body);
  }
  setTimeout(poll, POLL_MS);
}

async function setup() {
  if (!$("calibration")) return;
  const info = await callApi("GET", "/api/info");
  const truth = $("cal-measure-truth");
  truth.hidden = !(info.ok && info.body.demo);
  const measure = () => $("cal-measure").value;
  $("cal-start-wheel").addEventListener("click", () => call("POST", "/api/calibration/wheel-check",
    { distance: numberOf("cal-distance"), measure: measure() }));
  $("cal-start-squares").addEventListener("click", () => call("POST", "/api/calibration",
    { side: numberOf("cal-side"), runs: numberOf("cal-runs"), measure: measure() }));
  $("cal-measure-form").addEventListener("submit", (event) => {
    event.preventDefault();
    call("POST", "/api/calibration/measurement", { x: numberOf("cal-x"), y: numberOf("cal-y") })
      .then((r) => r.ok && say("measurement taken"));
  });
  $("cal-next").addEventListener("click", () => call("POST", "/api/calibration/next"));
  $("cal-abandon").addEventListener("click", () => call("DELETE", "/api/calibration"));
  $("cal-apply").addEventListener("click", () => call("POST", "/api/calibration/apply")
    .then((r) => r.ok && say("applied")));
  $("cal-download").addEventListener("click", download);
  poll();
}

setup();
