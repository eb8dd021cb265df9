// The 3D scene's embedding: on or off (remembered per browser), and nothing drawn while hidden.
//
// viser's client already renders on demand (react-three-fiber frameloop="demand"): a frame
// for 250 ms after each scene message or camera move, and one a second as a heartbeat, so a
// robot at rest costs almost nothing. What is left is done here, because the scene is a
// cross-origin iframe the page cannot reach into:
// - while the tab is hidden the iframe is taken out of the layout (display: none), so its
//   renderer has no frame to draw even where the browser keeps timers running;
// - "Scene off" unloads it (about:blank): no WebGL, no websocket, no scene traffic at all,
//   for machines too weak to draw it in software;
// - where this browser draws WebGL in software (no GPU: SwiftShader, llvmpipe), the scene is
//   drawn at 0.5 device pixels per CSS pixel (viser's `fixedDpr` URL setting: half the
//   resolution of an ordinary screen, whatever this one's): a frame of the 880 × 731 scene
//   took 160–230 ms of software rendering and read-back, 57 ms at half resolution.

const STORAGE_KEY = "p3dx.scene";
const SOFTWARE_RENDERERS = /swiftshader|llvmpipe|softpipe|software|basic render driver/i;
const LIGHT_DPR = 0.5;

/** True when this browser draws WebGL in software (no GPU); the renderer's name says so. */
export function softwareWebGL() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return false; // no WebGL at all: the scene cannot draw, nothing to lighten
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const renderer = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    gl.getExtension("WEBGL_lose_context")?.loseContext();
    return SOFTWARE_RENDERERS.test(renderer);
  } catch {
    return false;
  }
}

/** The scene's URL drawn at half resolution (viser reads `fixedDpr` when it loads). */
export function lightUrl(url) {
  const light = new URL(url);
  light.searchParams.set("fixedDpr", String(LIGHT_DPR));
  return light.toString();
}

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
    this.light = softwareWebGL();
    toggle.addEventListener("click", () => this.set(!this.on));
    document.addEventListener("visibilitychange", () => this.apply());
    this.apply();
  }

  /** The scene's URL, once the server has said where it is (null: no scene server). */
  setUrl(url) {
    this.url = url && this.light ? lightUrl(url) : url;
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
    this.frame.dataset.light = String(this.light);
    this.toggle.hidden = !available;
    this.toggle.textContent = this.on ? "Scene off" : "Scene on";
    this.toggle.setAttribute("aria-pressed", String(!this.on));
    const light = this.light ? " It is drawn at half resolution: this browser has no GPU." : "";
    this.toggle.title = this.on
      ? `Stop drawing the 3D scene in this browser (remembered here): for weak machines.${light}`
      : "Draw the 3D scene again";
    this.note.hidden = !(available && !this.on);
    document.body.classList.toggle("scene-off", available && !this.on);
  }
}
