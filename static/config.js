// Configuration forms (robot geometry, PID, LED): built from a field table, prefilled from
// GET /api/config/*, validated like the server does, and showing the firmware's result.

import { callApi, describeResult } from "./api.js";

const F32_MAX = 3.4028234663852886e38;
const U32_MAX = 4294967295;

/** Field kinds: "positive" f32 > 0, "real" any finite f32, "count" integer u32 > 0,
 * "volts" f32 above 0 V, "volts0" f32 of 0 V or more. */
const PID_TRIPLE = [
  ["proportional", "P", "real"],
  ["integral", "I", "real"],
  ["derivative", "D", "real"],
];

export const CONFIG_FORMS = {
  robot: {
    title: "Robot geometry",
    fields: [
      ["baseline", "Baseline (m)", "positive"],
      ["wheel_circumference_left", "Wheel circumference left (m)", "positive"],
      ["wheel_circumference_right", "Wheel circumference right (m)", "positive"],
      ["ticks_per_revolution_left", "Ticks / revolution left", "count"],
      ["ticks_per_revolution_right", "Ticks / revolution right", "count"],
    ],
  },
  pid: {
    title: "PID gains",
    groups: ["left", "right", "cross"],
    fields: PID_TRIPLE,
  },
  led: {
    title: "Battery LED",
    check: (body) => (body.voltage_red >= body.voltage_orange
      ? `Red below (${body.voltage_red} V) must be lower than Orange below ` +
        `(${body.voltage_orange} V): the LED turns orange first, then red`
      : null),
    fields: [
      ["voltage_red", "Red below (V)", "volts"],
      ["voltage_orange", "Orange below (V)", "volts"],
      ["voltage_hysteresis", "Hysteresis (V)", "volts0"],
      ["update_period", "Update period (ms)", "count"],
    ],
  },
};

/** Check one field's text; returns [value, null] or [null, error message]. */
export function parseField(text, kind) {
  const trimmed = String(text).trim();
  if (trimmed === "") return [null, "required"];
  const value = Number(trimmed);
  if (!Number.isFinite(value)) return [null, "must be a finite number"];
  if (kind === "count") {
    if (!Number.isInteger(value)) return [null, "must be a whole number"];
    if (value <= 0) return [null, "must be > 0"];
    if (value > U32_MAX) return [null, `must be ≤ ${U32_MAX}`];
    return [value, null];
  }
  if (Math.abs(value) > F32_MAX) return [null, "too large for a 32-bit float"];
  if (kind === "positive" && !(value > 0)) return [null, "must be > 0"];
  if (kind === "volts" && !(Math.fround(value) > 0)) return [null, "must be above 0 V"];
  if (kind === "volts0" && value < 0) return [null, "must be 0 V or more"];
  return [value, null];
}

/** A value as the firmware's float32 holds it, in the fewest digits that give back the same
 * float32 (0.6126105674500097 → "0.61261058"); whole numbers as they are. */
export function float32Text(value) {
  if (!Number.isFinite(value) || Number.isInteger(value)) return String(value);
  const held = Math.fround(value);
  for (let digits = 1; digits <= 9; digits += 1) {
    const text = String(Number(held.toPrecision(digits)));
    if (Math.fround(Number(text)) === held) return text;
  }
  return String(held);
}

/** The form's label for an API field path ("voltage_red", "left.proportional"). */
function labelOf(spec, path) {
  return fieldPaths(spec).find(([candidate]) => candidate === path)?.[1] ?? path;
}

/** A 422's errors in the form's words: its labels, not the API's field names. */
function validationText(spec, detail) {
  const names = fieldPaths(spec).map(([path, label]) => [path.split(".").at(-1), label]);
  return detail.map((error) => {
    const path = (error.loc ?? []).slice(1).join(".");
    let text = String(error.msg ?? "invalid");
    if (!spec.groups) for (const [name, label] of names) text = text.replaceAll(name, label);
    return path ? `${labelOf(spec, path)}: ${text}` : text;
  }).join("; ");
}

/** The input elements of a form, as [path, label, kind] with path like "left.proportional". */
function fieldPaths(spec) {
  if (!spec.groups) return spec.fields.map(([name, label, kind]) => [name, label, kind]);
  return spec.groups.flatMap((group) =>
    spec.fields.map(([name, label, kind]) => [`${group}.${name}`, `${group} ${label}`, kind]),
  );
}

/** Build the inputs of one config form inside `form` (a <form data-config="name">). */
function renderFields(form, name, spec) {
  const grid = form.querySelector(".fields");
  const makeInput = (path, label, kind) => {
    const input = document.createElement("input");
    input.type = "text";
    input.inputMode = kind === "count" ? "numeric" : "decimal";
    input.name = path;
    input.autocomplete = "off";
    input.dataset.kind = kind;
    input.dataset.testid = `${name}-${path.replace(".", "-")}`;
    input.setAttribute("aria-label", label);
    return input;
  };
  if (spec.groups) {
    grid.classList.add("pid-grid");
    grid.append(document.createElement("span"));
    for (const [, short] of spec.fields) grid.append(Object.assign(document.createElement("span"), { className: "col-head", textContent: short }));
    for (const group of spec.groups) {
      grid.append(Object.assign(document.createElement("span"), { className: "row-head", textContent: group }));
      for (const [field, short, kind] of spec.fields) {
        grid.append(makeInput(`${group}.${field}`, `${group} ${short}`, kind));
      }
    }
    return;
  }
  for (const [path, label, kind] of spec.fields) {
    const row = document.createElement("label");
    row.className = "field";
    row.append(Object.assign(document.createElement("span"), { textContent: label }));
    row.append(makeInput(path, label, kind));
    grid.append(row);
  }
}

/** Put the server's last accepted values into the form's inputs. */
function fill(form, spec, values) {
  if (!values || typeof values !== "object") return;
  for (const [path] of fieldPaths(spec)) {
    const value = path.split(".").reduce((obj, key) => (obj == null ? obj : obj[key]), values);
    if (value !== undefined && value !== null) form.elements[path].value = float32Text(value);
  }
}

/** Read and validate the form; returns {body} or {errors: [text]} (and marks bad inputs). */
function readForm(form, spec) {
  const body = {};
  const errors = [];
  for (const [path, label, kind] of fieldPaths(spec)) {
    const input = form.elements[path];
    const [value, error] = parseField(input.value, kind);
    input.classList.toggle("invalid", error !== null);
    if (error !== null) {
      errors.push(`${label}: ${error}`);
      continue;
    }
    const keys = path.split(".");
    let target = body;
    for (const key of keys.slice(0, -1)) target = target[key] ??= {};
    target[keys.at(-1)] = value;
  }
  if (errors.length) return { errors };
  const wrong = spec.check?.(body);
  return wrong ? { errors: [wrong] } : { body };
}

/** Show a result next to the form: kind is "ok", "error" or "pending". */
function showResult(form, kind, text) {
  const out = form.querySelector(".result");
  out.className = `result ${kind}`;
  out.textContent = text;
}

/** Text for a refusal: a 422 in the form's words, a firmware refusal with a hint on how to
 * get past it. */
function refusalText(result, mode, spec) {
  if (result.status === 422 && Array.isArray(result.body?.detail)) {
    return `Refused — ${validationText(spec, result.body.detail)}`;
  }
  const name = describeResult(result);
  if (name === "Error_Command_NotAvailable") {
    return mode() === "config" ? name : `${name} — switch to Config first`;
  }
  return name;
}

/** Wire every config form on the page; mode() gives the server's current mode. */
export function setupConfigForms(root, { mode }) {
  for (const form of root.querySelectorAll("form[data-config]")) {
    const name = form.dataset.config;
    const spec = CONFIG_FORMS[name];
    renderFields(form, name, spec);
    callApi("GET", `/api/config/${name}`).then((result) => {
      if (result.ok) fill(form, spec, result.body);
    });
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      const parsed = readForm(form, spec);
      if (parsed.errors) {
        showResult(form, "error", `Not sent — ${parsed.errors.join("; ")}`);
        return;
      }
      showResult(form, "pending", "Sending…");
      const result = await callApi("PUT", `/api/config/${name}`, parsed.body);
      if (!result.ok) {
        showResult(form, "error", refusalText(result, mode, spec));
        return;
      }
      // Success answers with the accepted values (or a {"result": "Ok"} body).
      const named = typeof result.body?.result === "string" ? result.body.result : "Ok";
      showResult(form, "ok", named);
      if (named === "Ok" && result.body && !("result" in result.body)) fill(form, spec, result.body);
    });
  }
}

/** Why configuration cannot be sent in `mode` (empty in Config mode, where it works); demo:
 * the page has a Power-cycle button to point to. */
export function configBlockedReason(mode, demo = false) {
  if (mode === "config") return "";
  if (mode === "run") {
    return "Configuration works in Config mode only, before the first Run: this firmware " +
      "cannot go back from Run to Config without a reset" +
      (demo ? " (Power-cycle, next to Run, resets the board)." : ".");
  }
  if (mode === "emergency") return "Configuration works in Config mode only (the robot is in Emergency).";
  return "Configuration works in Config mode only (the robot's mode is not known yet).";
}

/** Enable the config forms' Apply buttons in Config mode; elsewhere disable them and say why
 * (the fields stay editable, so values can be prepared). */
export function updateConfigForms(root, mode, note, { demo = false } = {}) {
  const reason = configBlockedReason(mode, demo);
  for (const form of root.querySelectorAll("form[data-config]")) {
    const button = form.querySelector("button[type=submit]");
    button.disabled = reason !== "";
    button.title = reason;
    form.classList.toggle("blocked", reason !== "");
  }
  note.textContent = reason;
  note.hidden = reason === "";
}
