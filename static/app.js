// The dashboard: wires server state, teleop inputs, e-stop, mode, telemetry and config forms.

import { ReconnectingSocket, accessToken, callApi, describeResult } from "./api.js";
import { setupConfigForms, updateConfigForms } from "./config.js";
import { EventLog, HistoryCursor, historyEntry, stateChanges } from "./eventlog.js";
import { SceneFocusGuard } from "./focus.js";
import { SceneEmbed } from "./scene.js";
import { setupBoardPanel, setupPowerCycle } from "./firmware.js";
import { GamepadInput } from "./gamepad.js";
import { JoystickInput } from "./joystick.js";
import { KeyboardInput } from "./keyboard.js";
import { MotionPanel } from "./motion.js";
import { enterReplay, replayText } from "./replay.js";
import { TeleopSender } from "./teleop.js";
import { TelemetryView } from "./telemetry.js";
import { setHidden, setText } from "./dom.js";
import { driveBlocker, driveHint, emergencySourceText, sceneUrl } from "./wording.js";

const $ = (testid) => document.querySelector(`[data-testid="${testid}"]`);

/** Everything the page knows about the server, updated from WebSockets and polling. */
const state = {
  info: null,
  mode: "unknown",
  emergency: false,
  emergencySource: null,
  driver: null,
  you: null,
  myIds: new Set(),
  youDrive: false,
  stalled: false,
  robotConnected: false,
  teleopOpen: false,
  odometryOpen: false,
  link: null,
  framesPerSecond: null,
  sceneHasKeys: false,
  lastSentWasZero: true,
  blocker: { code: "unknown", message: "waiting for the server's state" },
  warnings: [],
  replay: null,
  replayStatus: null,
};

const events = new EventLog($("event-list"));
const history = new HistoryCursor();
let lastTeleopState = null;
let announceConnected = false;

// Stopped for good once /api/info says this server replays (it refuses it by design).
const teleopSocket = new ReconnectingSocket("/ws/teleop", {
  onOpen: () => {
    state.teleopOpen = true;
    announceConnected = true; // after the history the server sends first: it is newer
    render();
  },
  onClose: () => {
    if (state.teleopOpen) events.add("link", "Lost the server — reconnecting");
    announceConnected = false;
    state.teleopOpen = false;
    lastTeleopState = null;
    state.blocker = { code: "unknown", message: "waiting for the server's state" };
    sender.stop({ sendZero: false });
    render();
  },
  onMessage: onTeleopMessage,
});

/** Whether this page may put a velocity command on the wire right now. */
function canDrive() {
  // The server says whether the robot may drive (`blocker`); the page adds only its own
  // connection and the driver's seat.
  return state.teleopOpen && !state.blocker && (state.youDrive || state.driver === null);
}

const speedSlider = $("speed-limit");
const sender = new TeleopSender(teleopSocket, {
  canDrive,
  limits: () => {
    // The slider sets the linear limit; the angular limit scales with it (never above the server's).
    const maxLinear = state.info?.limits?.max_linear ?? 0.5;
    const maxAngular = state.info?.limits?.max_angular ?? 1;
    const linear = Math.min(maxLinear, Number(speedSlider.value));
    return { linear, angular: Math.min(maxAngular, (maxAngular * linear) / maxLinear) };
  },
  onSend: (command) => {
    state.lastSentWasZero = command.linear === 0 && command.angular === 0;
    setText($("command-readout"),
      `${command.linear.toFixed(2)} m/s · ${command.angular.toFixed(2)} rad/s`);
  },
});

/** Stop this page's inputs; a zero goes out only if this page could drive (anything else is
 * refused by the server, and would come back as an error for the page's own housekeeping). */
function stopDriving() {
  sender.stop({ sendZero: canDrive() });
}

new KeyboardInput(sender, { onEmergency: engageEmergency });
new JoystickInput(sender, $("joystick"), $("joystick").querySelector(".knob"));
new GamepadInput(sender, { onStatus: (text) => ($("gamepad-status").textContent = text) });

// Stop at once whenever the operator may have lost sight of the page.
window.addEventListener("blur", () => {
  stopDriving();
  render();
});
window.addEventListener("focus", () => render());
document.addEventListener("visibilitychange", () => {
  if (document.visibilityState === "hidden") stopDriving();
});
window.addEventListener("pagehide", () => stopDriving());

// The scene: off on request (remembered per browser), not drawn while the tab is hidden.
const scene = new SceneEmbed($("viser-frame"), $("scene-toggle"), $("scene-off-note"));

// A click or drag in the 3D scene must not take the keyboard (and Space) away from the page.
new SceneFocusGuard($("viser-frame"), $("focus-sink"), {
  onChange: (sceneHasKeys) => {
    if (state.sceneHasKeys === sceneHasKeys) return;
    state.sceneHasKeys = sceneHasKeys;
    render();
  },
});

function onTeleopMessage(message) {
  if (message.type === "state") {
    state.mode = message.mode ?? "unknown";
    state.emergency = Boolean(message.emergency);
    state.driver = message.driver ?? null;
    state.you = message.you ?? null;
    if (state.you) state.myIds.add(state.you);
    state.youDrive = Boolean(message.you_drive);
    state.robotConnected = Boolean(message.connected);
    state.stalled = Boolean(message.stalled);
    state.blocker = message.blocker ?? null;
    state.warnings = message.warnings ?? [];
    if ("emergency_source" in message) state.emergencySource = message.emergency_source;
    logStateChanges(message);
    motionPanel.update(message.motion);
    if (!canDrive()) sender.stop({ sendZero: false });
    render();
  } else if (message.type === "error") {
    // A refused zero is the page's own housekeeping (stopping while not allowed to drive):
    // nothing the operator has to know about.
    if (state.lastSentWasZero) return;
    const text = message.message ?? "refused";
    events.add("refusal", `Refused: ${text}`);
    showMessage(text);
  } else if (message.type === "history") {
    for (const entry of history.fresh(message)) {
      const [kind, text] = historyEntry(entry, sourceSuffix);
      events.add(kind, text, entry.stamp);
    }
    if (announceConnected) events.add("link", "Connected to the server");
    announceConnected = false;
  }
}

/** Put what changed since the last state message in the event list. */
function logStateChanges(message) {
  const next = {
    connected: state.robotConnected, stalled: state.stalled, mode: state.mode,
    emergency: state.emergency, driver: state.driver, you: state.you,
  };
  for (const [kind, text] of stateChanges(lastTeleopState, next)) events.add(kind, text);
  // Back in Config (a power cycle): the last motion is history.
  if (lastTeleopState && lastTeleopState.mode !== next.mode && next.mode === "config") {
    motionPanel.forgetEnded();
  }
  lastTeleopState = next;
}

let messageTimer = null;
/** A short-lived note over the scene (server refusals, failed actions). */
function showMessage(text) {
  const toast = $("message");
  toast.textContent = text;
  toast.hidden = false;
  clearTimeout(messageTimer);
  messageTimer = setTimeout(() => (toast.hidden = true), 4000);
}

/** This page's id for the server (so the e-stop banner can say "this page"). */
function clientField() {
  return state.you ? { client: state.you } : {};
}

async function engageEmergency() {
  if (state.replay) return; // nothing to stop: a replay drives nothing
  sender.stop();
  state.emergency = true;
  // until the server's next state says otherwise: keys pressed now must not start the sender
  state.blocker = { code: "estop_latched", message: "the emergency stop is latched" };
  render();
  const result = await callApi("POST", "/api/emergency", { active: true, ...clientField() });
  if (!result.ok) refused(`E-stop: ${describeResult(result)}`);
  pollState();
}

async function releaseEmergency() {
  const release = { active: false, ...clientField() };
  let result = await callApi("POST", "/api/emergency", release);
  // The board left Run by itself and may drive in Config: only the operator can say it was
  // reset since (the wire cannot tell a reset from the button's long press).
  if (result.status === 409 && result.body?.board_reset_needed &&
      window.confirm(`${result.body.detail}\n\nHas the board been reset (power-cycled) since? ` +
                     "OK releases the e-stop. If it has NOT really been reset, its motors may " +
                     "drive the wheels in Config at the setpoint it still holds, with no " +
                     "watchdog, and only a new e-stop can stop them.")) {
    result = await callApi("POST", "/api/emergency", { ...release, board_reset: true });
  }
  if (!result.ok) refused(`Release: ${describeResult(result)}`);
  pollState();
}

async function requestMode(mode) {
  stopDriving();
  if (state.mode === mode) return;
  const result = await callApi("POST", "/api/mode", { mode });
  if (result.ok) {
    pollState();
    return;
  }
  if (mode === "config" && result.body?.sent === false && state.mode === "run") {
    // The server's reason is worded for API clients; on the page, point to the button.
    const reset = state.info?.demo ? "press Power-cycle (next to Run) to reset the board"
      : "reset the robot (its reset button)";
    refused(`Config: this firmware cannot leave Run without a reset — ${reset}, then ` +
            "configure before pressing Run.");
  } else {
    refused(`Mode ${mode}: ${describeResult(result)}`);
  }
  pollState();
}

/** A refused action of the operator's: a toast and an entry in the event list. */
function refused(text) {
  events.add("refusal", text);
  showMessage(text);
}

function emergencySourceSuffix() {
  return sourceSuffix(state.emergencySource);
}

/** " by <who latched the e-stop>", or "" when not known. */
function sourceSuffix(source) {
  const text = emergencySourceText(source, state.myIds);
  return text ? ` by ${text}` : "";
}

$("estop").addEventListener("click", engageEmergency);
$("estop-release").addEventListener("click", releaseEmergency);
$("mode-config").addEventListener("click", () => requestMode("config"));
$("mode-run").addEventListener("click", () => requestMode("run"));
$("take-over").addEventListener("click", () => teleopSocket.send({ type: "take_over" }));
speedSlider.addEventListener("input", () => render());

/** Demo only: how far each estimate is from the emulator's ground truth. */
function showDrift(drift) {
  $("odometry-drift").hidden = !drift;
  if (!drift) return;
  const text = (d) => `${d.position.toFixed(3)} m, ${((d.heading * 180) / Math.PI).toFixed(1)}°`;
  $("drift-host").textContent = text(drift.host);
  $("drift-firmware").textContent = text(drift.firmware);
}

let lastRx = null;
/** Read /api/state for link health, emergency source and mode (the WS covers the rest). */
async function pollState() {
  const result = await callApi("GET", "/api/state");
  if (!result.ok || !result.body) return;
  const body = result.body;
  state.mode = body.mode ?? state.mode;
  state.link = body.link ?? null;
  showDrift(body.drift);
  if (body.emergency && typeof body.emergency === "object") {
    state.emergency = Boolean(body.emergency.active);
    state.emergencySource = body.emergency.source ?? null;
  }
  if ("blocker" in body) state.blocker = body.blocker;
  if (Array.isArray(body.warnings)) state.warnings = body.warnings;
  if (state.link) {
    state.robotConnected = Boolean(state.link.connected);
    const now = performance.now();
    if (lastRx !== null && now > lastRx.t) {
      state.framesPerSecond = ((state.link.rx_frames - lastRx.count) * 1000) / (now - lastRx.t);
    }
    lastRx = { t: now, count: state.link.rx_frames };
  }
  if (!canDrive()) sender.stop({ sendZero: false });
  render();
}

// Stale after a few poll periods without a status answer (at least half a second: the page
// draws at 20 Hz and a loaded machine delays messages).
const ODOMETRY_HZ = 20;
const DRAW_PERIOD_MS = 1000 / ODOMETRY_HZ;
const telemetry = new TelemetryView($, {
  staleAfterS: () => Math.max(0.5, 5 / (state.info?.poll_hz ?? 50)),
});
const motionPanel = new MotionPanel($, callApi);

// 20 a second: what the page draws (every message costs the browser's processes a wake-up).
new ReconnectingSocket(`/ws/odometry?max_hz=${ODOMETRY_HZ}`, {
  onOpen: () => {
    state.odometryOpen = true;
    render();
  },
  onClose: () => {
    state.odometryOpen = false;
    render();
  },
  onMessage: (odometry) => {
    telemetry.push(odometry);
    motionPanel.update(odometry.motion);
  },
});

/** Redraw the plots and odometry readouts 20 times a second while the tab is shown. A timer,
 * not requestAnimationFrame: a frame requested costs the browser a frame even when nothing
 * changed, and these draws touch the page only when something did. */
function animate() {
  if (document.visibilityState === "hidden") return;
  telemetry.draw();
  motionPanel.draw();
}

/** Show the state: banners, mode switch, driver, e-stop, link health, hints. */
function render() {
  if (state.replay) {
    renderReplay();
    return;
  }
  document.body.classList.toggle("in-emergency", state.emergency);
  document.body.classList.toggle("driving", sender.sending);
  const socketsUp = state.teleopOpen && state.odometryOpen;
  const banner = $("connection-banner");
  setHidden(banner, socketsUp && state.robotConnected);
  setText(banner, !socketsUp
    ? "Disconnected — reconnecting…"
    : "Robot link down — the server is reconnecting to the robot…");
  const emergencyBanner = $("emergency-banner");
  setHidden(emergencyBanner, !state.emergency);
  setText(emergencyBanner,
    `EMERGENCY STOP latched${emergencySourceSuffix()} — press Release to continue`);
  $("estop").classList.toggle("latched", state.emergency);
  $("estop").querySelector(".estop-main").textContent = state.emergency ? "STOPPED" : "E-STOP";
  $("estop-release").disabled = !state.emergency;

  setText($("mode-value"), state.mode);
  $("mode-value").dataset.mode = state.mode;
  for (const button of document.querySelectorAll(".mode .seg")) {
    button.classList.toggle("selected", button.dataset.mode === state.mode);
  }
  const othersDrive = state.driver !== null && !state.youDrive;
  const blocker = driveBlocker(state);
  $("driver-status").querySelector(".driver-text").textContent = !state.teleopOpen
    ? "Offline — not connected to the server"
    : othersDrive
      ? "Viewer — another client drives"
      : blocker
        ? `Not driving — ${blocker}`
        : "You are driving";
  const role = !state.teleopOpen ? "offline" : othersDrive ? "viewer" : blocker ? "blocked" : "driver";
  $("driver-status").dataset.role = role;
  $("driver-status").dataset.seat = !state.teleopOpen ? "none" : othersDrive ? "other" : "yours";
  setHidden($("take-over"), !othersDrive || !state.teleopOpen);
  if (state.emergency) {
    setText($("command-readout"), "0.00 m/s · 0.00 rad/s (e-stop)");
  } else if ($("command-readout").textContent.endsWith("(e-stop)")) {
    setText($("command-readout"), "0.00 m/s · 0.00 rad/s");
  }
  updateConfigForms(document, state.mode, $("config-note"), { demo: Boolean(state.info?.demo) });

  setText($("mode-hint"), driveHint(state));
  setHidden($("mode-hint"), $("mode-hint").textContent === "");
  const warnings = $("board-warnings");
  const warningText = (state.warnings ?? []).join(" · ");
  setText(warnings, warningText);
  setHidden(warnings, warningText === "");
  setText($("speed-value"), `${Number(speedSlider.value).toFixed(2)} m/s`);

  renderLink();
}

/** A replaying server: what is replayed and where, no controls that cannot work. */
function renderReplay() {
  const banner = $("connection-banner");
  setHidden(banner, state.odometryOpen);
  setText(banner, "Disconnected — reconnecting…");
  setHidden($("emergency-banner"), true);
  setText($("mode-value"), "replay");
  $("mode-value").dataset.mode = "replay";
  const driver = $("driver-status");
  driver.querySelector(".driver-text").textContent = replayText(state.replay, state.replayStatus);
  driver.dataset.role = "replay";
  driver.dataset.seat = "none";
  setHidden($("mode-hint"), true);
  renderLink();
}

/** The link card's figures. */
function renderLink() {
  const link = state.link;
  if (link) {
    setText($("link-fps"), state.framesPerSecond === null ? "–" : state.framesPerSecond.toFixed(0));
    setText($("link-crc"), String(link.crc_errors ?? "–"));
    setText($("link-timeouts"), String(link.timeouts ?? "–"));
    setText($("link-rtt"), Number.isFinite(link.rtt_ms) ? link.rtt_ms.toFixed(1) : "–");
    setText($("link-url"), link.url ?? "");
    // the link's own word, from the first missed answer (before it counts as a stall)
    const silent = link.connected && link.answering === false;
    const answering = $("link-answering");
    const text = silent ? (link.stalled ? "The board went silent (stalled)" : "The board is not answering") : "";
    setText(answering, text);
    setHidden(answering, text === "");
  }
}

/** Load /api/info (retrying until the server answers), then embed the 3D scene. */
async function loadInfo() {
  const result = await callApi("GET", "/api/info");
  if (!result.ok || !result.body) {
    setTimeout(loadInfo, 2000);
    return;
  }
  state.info = result.body;
  if (state.info.replay) {
    teleopSocket.stop();
    state.replay = state.info.replay;
    enterReplay((status) => {
      state.replayStatus = status;
      render();
    });
  }
  const limits = state.info.limits ?? {};
  if (Number.isFinite(limits.max_linear) && limits.max_linear > 0) {
    // min = step, so the range's steps end exactly on the limit (0.75, not 0.74)
    const step = limits.max_linear / 40;
    speedSlider.min = String(step);
    speedSlider.step = String(step);
    speedSlider.max = String(limits.max_linear);
    speedSlider.value = String(step * 20);
  }
  scene.setUrl(state.info.viser_url ? sceneUrl(state.info.viser_url) : null);
  setupPowerCycle(state.info, showMessage);
  setupBoardPanel(state.info, showMessage);
  const demo = state.info.demo ? " · demo (emulated robot)" : "";
  setHidden($("scene-legend"), !(state.info.demo && state.info.viser_url));
  setText($("about"), `p3dx-web ${state.info.version ?? ""}${demo} · poll ${state.info.poll_hz ?? "?"} Hz`);
  if (state.info.token_required && !accessToken()) {
    showMessage("This server needs an access token: open the page with ?token=…");
  }
  render();
}

setupConfigForms(document, { mode: () => state.mode });
loadInfo();
pollState();
setInterval(pollState, 1000);
render();
setInterval(animate, DRAW_PERIOD_MS);
