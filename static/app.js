// The dashboard: wires server state, teleop inputs, e-stop, mode, telemetry and config forms.

import { ReconnectingSocket, accessToken, callApi, describeResult } from "./api.js";
import { setupConfigForms } from "./config.js";
import { setupFirmwareNotes } from "./firmware.js";
import { GamepadInput } from "./gamepad.js";
import { JoystickInput } from "./joystick.js";
import { KeyboardInput } from "./keyboard.js";
import { MotionPanel } from "./motion.js";
import { TeleopSender } from "./teleop.js";
import { TelemetryView } from "./telemetry.js";

const $ = (testid) => document.querySelector(`[data-testid="${testid}"]`);

/** Everything the page knows about the server, updated from WebSockets and polling. */
const state = {
  info: null,
  mode: "unknown",
  emergency: false,
  emergencySource: null,
  driver: null,
  you: null,
  youDrive: false,
  robotConnected: false,
  teleopOpen: false,
  odometryOpen: false,
  link: null,
  framesPerSecond: null,
};

const teleopSocket = new ReconnectingSocket("/ws/teleop", {
  onOpen: () => {
    state.teleopOpen = true;
    render();
  },
  onClose: () => {
    state.teleopOpen = false;
    sender.stop({ sendZero: false });
    render();
  },
  onMessage: onTeleopMessage,
});

/** Whether this page may put a velocity command on the wire right now. */
function canDrive() {
  return (
    state.teleopOpen &&
    state.robotConnected &&
    state.mode === "run" &&
    !state.emergency &&
    (state.youDrive || state.driver === null)
  );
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
    $("command-readout").textContent =
      `${command.linear.toFixed(2)} m/s · ${command.angular.toFixed(2)} rad/s`;
  },
});

new KeyboardInput(sender, { onEmergency: engageEmergency });
new JoystickInput(sender, $("joystick"), $("joystick").querySelector(".knob"));
new GamepadInput(sender, { onStatus: (text) => ($("gamepad-status").textContent = text) });

// Stop at once whenever the operator may have lost sight of the page.
window.addEventListener("blur", () => {
  sender.stop();
  render();
});
window.addEventListener("focus", () => render());
document.addEventListener("visibilitychange", () => {
  if (document.visibilityState === "hidden") sender.stop();
});
window.addEventListener("pagehide", () => sender.stop());

function onTeleopMessage(message) {
  if (message.type === "state") {
    state.mode = message.mode ?? "unknown";
    state.emergency = Boolean(message.emergency);
    state.driver = message.driver ?? null;
    state.you = message.you ?? null;
    state.youDrive = Boolean(message.you_drive);
    state.robotConnected = Boolean(message.connected);
    motionPanel.update(message.motion);
    if (!canDrive()) sender.stop({ sendZero: false });
    render();
  } else if (message.type === "error") {
    showMessage(message.message ?? "refused");
  }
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

async function engageEmergency() {
  sender.stop();
  state.emergency = true;
  render();
  const result = await callApi("POST", "/api/emergency", { active: true });
  if (!result.ok) showMessage(`E-stop: ${describeResult(result)}`);
  pollState();
}

async function releaseEmergency() {
  const result = await callApi("POST", "/api/emergency", { active: false });
  if (!result.ok) showMessage(`Release: ${describeResult(result)}`);
  pollState();
}

async function requestMode(mode) {
  sender.stop();
  if (state.mode === mode) return;
  const result = await callApi("POST", "/api/mode", { mode });
  if (!result.ok) showMessage(`Mode ${mode}: ${describeResult(result)}`);
  pollState();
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

const telemetry = new TelemetryView($);
const motionPanel = new MotionPanel($, callApi);

new ReconnectingSocket("/ws/odometry", {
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

/** Redraw the plots and odometry readouts at most ~20 times a second. */
function animate() {
  telemetry.draw();
  motionPanel.draw();
  setTimeout(() => requestAnimationFrame(animate), 50);
}

/** Show the state: banners, mode switch, driver, e-stop, link health, hints. */
function render() {
  document.body.classList.toggle("in-emergency", state.emergency);
  document.body.classList.toggle("driving", sender.sending);
  const socketsUp = state.teleopOpen && state.odometryOpen;
  const banner = $("connection-banner");
  banner.hidden = socketsUp && state.robotConnected;
  banner.textContent = !socketsUp
    ? "Disconnected — reconnecting…"
    : "Robot link down — the server is reconnecting to the robot…";
  const emergencyBanner = $("emergency-banner");
  emergencyBanner.hidden = !state.emergency;
  const source = state.emergencySource ? ` (${state.emergencySource})` : "";
  emergencyBanner.textContent = `EMERGENCY STOP latched${source} — press Release to continue`;
  $("estop").classList.toggle("latched", state.emergency);
  $("estop").querySelector(".estop-main").textContent = state.emergency ? "STOPPED" : "E-STOP";
  $("estop-release").disabled = !state.emergency;

  $("mode-value").textContent = state.mode;
  $("mode-value").dataset.mode = state.mode;
  for (const button of document.querySelectorAll(".mode .seg")) {
    button.classList.toggle("selected", button.dataset.mode === state.mode);
  }
  const othersDrive = state.driver !== null && !state.youDrive;
  $("driver-status").querySelector(".driver-text").textContent = !state.teleopOpen
    ? "Offline"
    : othersDrive
      ? "Viewer — another client drives"
      : state.youDrive
        ? "You are driving"
        : "Nobody drives — you can";
  $("driver-status").dataset.role = !state.teleopOpen ? "offline" : othersDrive ? "viewer" : "driver";
  $("take-over").hidden = !othersDrive || !state.teleopOpen;

  $("mode-hint").textContent = driveHint();
  $("mode-hint").hidden = $("mode-hint").textContent === "";
  $("speed-value").textContent = `${Number(speedSlider.value).toFixed(2)} m/s`;

  const link = state.link;
  if (link) {
    $("link-fps").textContent = state.framesPerSecond === null ? "–" : state.framesPerSecond.toFixed(0);
    $("link-crc").textContent = String(link.crc_errors ?? "–");
    $("link-timeouts").textContent = String(link.timeouts ?? "–");
    $("link-rtt").textContent = Number.isFinite(link.rtt_ms) ? link.rtt_ms.toFixed(1) : "–";
    $("link-url").textContent = link.url ?? "";
  }
}

/** What keeps the operator from driving right now, in words (empty when they can). */
function driveHint() {
  if (!state.teleopOpen) return "Disconnected from the server";
  if (!state.robotConnected) return "No link to the robot";
  if (state.emergency) return ""; // the emergency banner says it
  if (state.mode === "config") return "Config mode — switch to Run to drive";
  if (state.mode !== "run") return `Mode ${state.mode} — switch to Run to drive`;
  if (state.driver !== null && !state.youDrive) return "Another client drives — Take over";
  if (!document.hasFocus()) return "Keyboard paused — click the panel to drive with the keys";
  return "";
}

const LOOPBACK_NAMES = ["127.0.0.1", "localhost"];

/**
 * The URL to embed the viser scene from. On loopback the scene gets the other loopback name
 * than the page (127.0.0.1 ↔ localhost): a different site, so the browser renders it in its
 * own process and its software-WebGL load cannot starve this page's teleop timers.
 */
function sceneUrl(viserUrl) {
  const url = new URL(viserUrl, window.location.href);
  const page = window.location.hostname;
  if (url.hostname === "0.0.0.0" || url.hostname === "[::]") url.hostname = page;
  if (LOOPBACK_NAMES.includes(page) && LOOPBACK_NAMES.includes(url.hostname)) {
    url.hostname = page === "localhost" ? "127.0.0.1" : "localhost";
  }
  return url.toString();
}

/** Load /api/info (retrying until the server answers), then embed the 3D scene. */
async function loadInfo() {
  const result = await callApi("GET", "/api/info");
  if (!result.ok || !result.body) {
    setTimeout(loadInfo, 2000);
    return;
  }
  state.info = result.body;
  const limits = state.info.limits ?? {};
  if (Number.isFinite(limits.max_linear) && limits.max_linear > 0) {
    speedSlider.max = String(limits.max_linear);
    speedSlider.step = String(Math.max(0.01, limits.max_linear / 40));
    speedSlider.value = String(limits.max_linear / 2);
  }
  if (state.info.viser_url) $("viser-frame").src = sceneUrl(state.info.viser_url);
  setupFirmwareNotes(state.info, showMessage);
  const demo = state.info.demo ? " · demo (emulated robot)" : "";
  $("about").textContent = `p3dx-web ${state.info.version ?? ""}${demo} · poll ${state.info.poll_hz ?? "?"} Hz`;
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
animate();
