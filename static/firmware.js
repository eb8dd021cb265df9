// What the stock firmware cannot do, said where it matters: config works only before Run,
// and (demo only) a power-cycle button that resets the emulated board like its reset button.

import { callApi, describeResult } from "./api.js";

const $ = (testid) => document.querySelector(`[data-testid="${testid}"]`);

/** Show the config-before-Run note and, in demo, the power-cycle button; report via say(). */
export function setupFirmwareNotes(info, say) {
  const note = $("config-note");
  if (note) {
    note.hidden = info.firmware !== "stock";
    note.textContent = "On this firmware, configuration works only before Run: leaving Run " +
      "needs a reset of the board" + (info.demo ? " (Power-cycle above)." : " (its reset button).");
  }
  const button = $("power-cycle");
  if (!button || !info.demo) return;
  button.hidden = false;
  button.addEventListener("click", async () => {
    button.disabled = true;
    const result = await callApi("POST", "/api/demo/power-cycle");
    button.disabled = false;
    say(result.ok ? `Board power-cycled: now in ${result.body.mode}`
                  : `Power-cycle: ${describeResult(result)}`);
  });
}
