// The demo's Power-cycle button: resets the emulated board like the robot's reset button
// (this firmware cannot leave Run for Config without one).

import { callApi, describeResult } from "./api.js";

/** In demo, show the power-cycle button by the mode controls; report through say(). */
export function setupPowerCycle(info, say) {
  const button = document.querySelector('[data-testid="power-cycle"]');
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
