// Recording card: a record button with a running indicator, and the recordings to download.
// Self-contained: it only needs api.js and the #recording card in index.html.

import { accessToken, callApi, describeResult } from "./api.js";

const POLL_MS = 1000;
const card = document.querySelector('[data-testid="recording"]');

function formatBytes(n) {
  if (n >= 2 ** 20) return `${(n / 2 ** 20).toFixed(1)} MiB`;
  if (n >= 1024) return `${(n / 1024).toFixed(0)} KiB`;
  return `${n} B`;
}

function formatDuration(s) {
  const whole = Math.max(0, Math.round(s));
  const m = Math.floor(whole / 60);
  return `${m}:${String(whole % 60).padStart(2, "0")}`;
}

function downloadUrl(name) {
  const url = new URL(`/api/recordings/${encodeURIComponent(name)}`, window.location.href);
  const token = accessToken();
  if (token) url.searchParams.set("token", token);
  return url.toString();
}

function showStatus(status) {
  const button = card.querySelector('[data-testid="record-button"]');
  const indicator = card.querySelector('[data-testid="record-indicator"]');
  const text = card.querySelector('[data-testid="record-status"]');
  button.dataset.active = status.active ? "true" : "false";
  button.textContent = status.active ? "Stop recording" : "Record";
  button.setAttribute("aria-pressed", status.active ? "true" : "false");
  indicator.hidden = !status.active;
  if (status.active) {
    text.textContent = `${status.file} · ${formatDuration(status.elapsed)}`;
  } else if (status.error) {
    text.textContent = status.error;
  } else {
    text.textContent = status.file ? `last: ${status.file}` : "not recording";
  }
  text.classList.toggle("error", Boolean(status.error) && !status.active);
}

function showList(items) {
  const list = card.querySelector('[data-testid="recordings-list"]');
  list.replaceChildren(...items.slice(-5).reverse().map((item) => {
    const li = document.createElement("li");
    const link = document.createElement("a");
    link.href = downloadUrl(item.name);
    link.download = item.name;
    link.textContent = item.name;
    li.append(link, ` ${formatBytes(item.size)} · ${formatDuration(item.duration)}`);
    return li;
  }));
}

// ---- replay (the server was started with --replay FILE) ----

function showReplay(status) {
  const box = card.querySelector('[data-testid="replay"]');
  box.hidden = false;
  const play = box.querySelector('[data-testid="replay-play"]');
  play.textContent = status.playing ? "Pause" : "Play";
  play.dataset.playing = status.playing ? "true" : "false";
  const seek = box.querySelector('[data-testid="replay-seek"]');
  seek.max = String(status.duration);
  if (document.activeElement !== seek) seek.value = String(status.position);
  box.querySelector('[data-testid="replay-time"]').textContent =
    `${formatDuration(status.position)} / ${formatDuration(status.duration)} · ${status.file}`;
  const pose = status.recorded?.pose;
  box.querySelector('[data-testid="replay-recorded"]').textContent = pose
    ? `recorded estimate: x ${pose.x.toFixed(3)} m · y ${pose.y.toFixed(3)} m · ` +
      `θ ${(pose.theta * 180 / Math.PI).toFixed(1)}°`
    : "";
  const speed = box.querySelector('[data-testid="replay-speed"]');
  if (document.activeElement !== speed) speed.value = String(status.speed);
  // the top bar shows the file and the position too (app.js)
  window.dispatchEvent(new CustomEvent("p3dx-replay", { detail: status }));
}

async function controlReplay(change) {
  const result = await callApi("POST", "/api/replay", change);
  if (result.ok) showReplay(result.body);
}

async function refreshReplay() {
  const result = await callApi("GET", "/api/replay");
  if (result.ok) showReplay(result.body);
}

function startReplay() {
  const box = card.querySelector('[data-testid="replay"]');
  card.querySelector(".record-controls").hidden = true;
  box.querySelector('[data-testid="replay-play"]').addEventListener("click", (event) => {
    controlReplay({ playing: event.currentTarget.dataset.playing !== "true" });
  });
  box.querySelector('[data-testid="replay-seek"]').addEventListener("change", (event) => {
    controlReplay({ position: Number(event.currentTarget.value) });
  });
  box.querySelector('[data-testid="replay-speed"]').addEventListener("change", (event) => {
    controlReplay({ speed: Number(event.currentTarget.value) });
  });
  setInterval(refreshReplay, POLL_MS / 4);
}

async function refresh() {
  const status = await callApi("GET", "/api/recording");
  if (status.status === 503) {  // the record extra is not installed: no card
    card.hidden = true;
    return false;
  }
  card.hidden = false;
  if (status.ok) showStatus(status.body);
  const list = await callApi("GET", "/api/recordings");
  if (list.ok) showList(list.body);
  return true;
}

async function toggle(event) {
  const button = event.currentTarget;
  const active = button.dataset.active !== "true";
  button.disabled = true;
  const result = await callApi("POST", "/api/recording", { active });
  button.disabled = false;
  if (result.ok) showStatus(result.body);
  else card.querySelector('[data-testid="record-status"]').textContent = describeResult(result);
  refresh();
}

async function start() {
  const replay = await callApi("GET", "/api/replay");
  if (replay.ok) {
    card.hidden = false;
    card.querySelector("h2 .title").textContent = "Replay";
    showReplay(replay.body);
    startReplay();
    return;
  }
  card.querySelector('[data-testid="record-button"]').addEventListener("click", toggle);
  if (await refresh()) setInterval(refresh, POLL_MS);
}

if (card) start();
