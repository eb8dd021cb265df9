// The 3D scene's embedding: on or off (remembered per browser), and nothing drawn while hidden.
//
// viser's client already renders on demand (react-three-fiber frameloop="demand"): a frame
// for 250 ms after each scene message or camera move, and one a second as a heartbeat, so a
// robot at rest costs almost nothing. What is left is done here, because the scene is a
// cross-origin iframe the page cannot reach into:
// - while the tab is hidden the iframe is taken out of the layout (display: none), so its
//   renderer has no frame to draw even where the browser keeps timers running;
// - "Scene off" unloads it (about:blank): no WebGL, no websocket, no scene traffic at all,
//   for machines too weak to draw it in software.

const STORAGE_KEY = "p3dx.scene";

/** Whether this browser wants the scene (default: on). */
export function sceneWanted(storage = window.localStorage) {
  try {
    return storage.getItem(STORAGE_KEY) !== "off";
  } catch {
    return true; // storage blocked: the default
  }
}

function remember(on, storage = window.localStorage) {
  try {
    storage.setItem(STORAGE_KEY, on ? "on" : "off");
  } catch {
    // storage blocked: on for this page only
  }
}

export class SceneEmbed {
  /** frame: the iframe; toggle: the on/off button; note: shown while the scene is off. */
  constructor(frame, toggle, note) {
    this.frame = frame;
    this.toggle = toggle;
    this.note = note;
    this.url = null;
    this.on = sceneWanted();
    toggle.addEventListener("click", () => this.set(!this.on));
    document.addEventListener("visibilitychange", () => this.apply());
    this.apply();
  }

  /** The scene's URL, once the server has said where it is (null: no scene server). */
  setUrl(url) {
    this.url = url;
    this.apply();
  }

  /** Switch the scene on or off for this browser. */
  set(on) {
    this.on = on;
    remember(on);
    this.apply();
  }

  apply() {
    const available = Boolean(this.url);
    const showing = available && this.on;
    const wanted = showing ? this.url : "about:blank";
    if (this.frame.getAttribute("src") !== wanted) this.frame.setAttribute("src", wanted);
    this.frame.hidden = !showing || document.visibilityState === "hidden";
    this.frame.dataset.state = !showing ? "off" : this.frame.hidden ? "paused" : "on";
    this.toggle.hidden = !available;
    this.toggle.textContent = this.on ? "Scene off" : "Scene on";
    this.toggle.setAttribute("aria-pressed", String(!this.on));
    this.toggle.title = this.on
      ? "Stop drawing the 3D scene in this browser (remembered here): for weak machines"
      : "Draw the 3D scene again";
    this.note.hidden = !(available && !this.on);
    document.body.classList.toggle("scene-off", available && !this.on);
  }
}
