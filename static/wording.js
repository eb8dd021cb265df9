// What the page tells the operator, in words: why it cannot drive, who latched the e-stop,
// and where the 3D scene is embedded from. Pure functions of the page's state. Whether the
// robot may drive is the server's to say (`state.blocker`, its reason code and message):
// the page only shows it, and decides nothing of its own but its connection and seat.

/** The server's words for a blocker, short, for the codes the page names by itself. */
const SHORT = {
  link_down: "no link to the robot",
  estop_latched: "e-stop latched",
};

/** Why this page cannot drive now, short (empty when it can, or when another client drives). */
export function driveBlocker(state) {
  if (!state.teleopOpen) return "not connected to the server";
  const blocker = state.blocker;
  if (!blocker) return "";
  if (blocker.code === "not_run" && state.mode === "config") return "Config mode (press Run)";
  return SHORT[blocker.code] ?? blocker.message;
}

/** What keeps the operator from driving right now, in words (empty when they can). */
export function driveHint(state) {
  if (state.sceneHasKeys) return "Keys are going to the 3D scene — taking them back…";
  if (!state.teleopOpen) return "Disconnected from the server";
  const blocker = state.blocker;
  if (blocker?.code === "estop_latched") return ""; // the emergency banner says it
  if (blocker?.code === "not_run" && state.mode === "config") {
    return "Config mode — switch to Run to drive";
  }
  if (blocker) return blocker.message;
  if (state.driver !== null && !state.youDrive) return "Another client drives — Take over";
  if (!document.hasFocus()) return "Keyboard paused — click the panel to drive with the keys";
  return "";
}

/** Who latched the e-stop (the server's `source`), in the operator's words; myIds: this
 * page's teleop client ids. */
export function emergencySourceText(source, myIds) {
  if (!source) return "";
  if (source.startsWith("page:")) return myIds.has(source.slice(5)) ? "this page" : "another dashboard";
  if (source === "api") return "a REST client";
  if (source === "firmware") return "the board (its watchdog or user button)";
  return source;
}

const LOOPBACK_NAMES = ["127.0.0.1", "localhost"];

/**
 * The URL to embed the viser scene from. On loopback the scene gets the other loopback name
 * than the page (127.0.0.1 ↔ localhost): a different site, so the browser renders it in its
 * own process and its software-WebGL load cannot starve this page's teleop timers.
 */
export function sceneUrl(viserUrl) {
  const url = new URL(viserUrl, window.location.href);
  const page = window.location.hostname;
  if (url.hostname === "0.0.0.0" || url.hostname === "[::]") url.hostname = page;
  if (LOOPBACK_NAMES.includes(page) && LOOPBACK_NAMES.includes(url.hostname)) {
    url.hostname = page === "localhost" ? "127.0.0.1" : "localhost";
  }
  return url.toString();
}

