// A replaying server (`--replay FILE`): the page says so, with the file and the position, and
// hides every control that cannot work (driving, mode, e-stop, configuration, calibration).
// The position comes from the replay card (recording.js), which polls /api/replay.

/** "1:05" for 65 s. */
export function formatClock(seconds) {
  const whole = Math.max(0, Math.round(Number(seconds) || 0));
  return `${Math.floor(whole / 60)}:${String(whole % 60).padStart(2, "0")}`;
}

/** The top bar's text for a replay of file, at status (GET /api/replay; null before the first). */
export function replayText(file, status) {
  const where = status
    ? ` · ${formatClock(status.position)} / ${formatClock(status.duration)}` +
      (status.playing ? "" : " (paused)")
    : "";
  return `Replay (read-only) — ${file}${where}`;
}

/** Switch the page to replay; onStatus(status) gets each replay status the card shows. */
export function enterReplay(onStatus) {
  document.body.classList.add("replay");
  window.addEventListener("p3dx-replay", (event) => onStatus(event.detail));
}
