// The page's event list: link up/down, mode changes, e-stops, refusals and board events,
// newest first, as they reach this page.

/** A bounded list of timestamped entries in a <ol>. */
export class EventLog {
  constructor(list, { max = 30 } = {}) {
    this.list = list;
    this.max = max;
  }

  /** Add one entry (kind: "link", "mode", "estop", "refusal", "board", "driver"), at the Unix
   * time stampS (s; now when left out); returns it. */
  add(kind, text, stampS = null) {
    const item = document.createElement("li");
    item.dataset.kind = kind;
    const time = document.createElement("time");
    const when = stampS === null ? new Date() : new Date(stampS * 1000);
    time.textContent = when.toLocaleTimeString([], { hour12: false });
    const body = document.createElement("span");
    body.textContent = text;
    item.append(time, body);
    this.list.prepend(item);
    while (this.list.children.length > this.max) this.list.lastElementChild.remove();
    return item;
  }

  /** Change the text of an entry already shown (a detail that arrived later). */
  update(item, text) {
    const body = item?.querySelector("span");
    if (body) body.textContent = text;
  }
}

/** Entries for what changed between two state messages from /ws/teleop. */
export function stateChanges(before, after, describeSource) {
  const changes = [];
  if (before === null) return changes;
  if (before.connected !== after.connected) {
    changes.push(["link", after.connected ? "Robot link up" : "Robot link down"]);
  }
  if (before.stalled !== after.stalled && after.connected) {
    changes.push(["link", after.stalled ? "The board went silent (stalled)" : "The board answers again"]);
  }
  if (before.mode !== after.mode) changes.push(["mode", `Mode ${before.mode} → ${after.mode}`]);
  if (before.emergency !== after.emergency) {
    changes.push(["estop", after.emergency ? `E-stop latched${describeSource()}` : "E-stop released"]);
  }
  if (before.driver !== after.driver) {
    const text = after.driver === null
      ? "Nobody drives now"
      : after.driver === after.you ? "You hold the driver's seat" : "Another client drives now";
    changes.push(["driver", text]);
  }
  return changes;
}

/** The entry for an unsolicited frame from the board ({"type": "event", "kind": ...}). */
export function boardEventText(event) {
  if (event.message) return event.message; // the server's own words (estop_latched, …)
  const names = { fault_pin: "motor driver fault pin", uart_error: "UART error on the board" };
  const name = names[event.kind] ?? event.kind ?? "event";
  const detail = event.result ? ` (${event.result})` : "";
  return `Board: ${name}${detail}`;
}
