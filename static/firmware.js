// The demo's Power-cycle button: resets the emulated board like the robot's reset button
// (this firmware cannot leave Run for Config without one); its Board panel: the emulated
// board's own inputs (user and motors buttons, battery), through POST /api/demo/board.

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

const BOARD_DONE = {
  "user-short": () => "User button pressed: released after 0.3 s (Emergency_Begin)",
  "user-long": () => "User button held: released after 2 s on the board's clock (Emergency_End)",
  "motors-click": (board) => `Motors button pressed: the drivers are ` +
    `${board.motors_enabled.every(Boolean) ? "on" : "off"}`,
  battery: (board) => `Battery set: ${board.battery_volts.toFixed(2)} V`,
};

/** In demo, show the Board panel by the Power-cycle button; report through say(). */
export function setupBoardPanel(info, say) {
  const panel = document.querySelector('[data-testid="board-panel"]');
  if (!panel || !info.demo) return;
  panel.hidden = false;
  const act = async (body) => {
    const result = await callApi("POST", "/api/demo/board", body);
    say(result.ok ? BOARD_DONE[body.action](result.body.board)
                  : `Board: ${describeResult(result)}`);
  };
  const buttons = {
    "board-user-short": "user-short",
    "board-user-long": "user-long",
    "board-motors": "motors-click",
  };
  for (const [testid, action] of Object.entries(buttons)) {
    panel.querySelector(`[data-testid="${testid}"]`).addEventListener("click", () => act({ action }));
  }
  const form = panel.querySelector('[data-testid="board-battery-form"]');
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const volts = Number(panel.querySelector('[data-testid="board-battery"]').value);
    act({ action: "battery", volts });
  });
}
