// The page's event list, newest first: the server's history (link, stall, mode, e-stop and
// board events, sent by /ws/teleop on connect and as they happen) and the page's own entries
// (server connection, driver seat, refusals).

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

/** The page's own entries for what changed between two state messages from /ws/teleop:
 * the driver seat (the rest comes from the server's history). */
export function stateChanges(before, after) {
  const changes = [];
  if (before === null) return changes;
  if (before.driver !== after.driver) {
    const text = after.driver === null
      ? "Nobody drives now"
      : after.driver === after.you ? "You hold the driver's seat" : "Another client drives now";
    changes.push(["driver", text]);
  }
  return changes;
}

/** [kind, text] for one entry of the server's history; sourceText(source) names who latched
 * an e-stop (" by this page", or ""). */
export function historyEntry(entry, sourceText) {
  switch (entry.kind) {
    case "link":
      return ["link", entry.connected ? "Robot link up"
        : `Robot link down${entry.reason ? ` (${entry.reason})` : ""}`];
    case "stall":
      return ["link", entry.stalled ? "The board went silent (stalled)" : "The board answers again"];
    case "mode":
      return ["mode", `Mode ${entry.previous} → ${entry.mode}`];
    case "estop":
      return ["estop", entry.latched ? `E-stop latched${sourceText(entry.source)}` : "E-stop released"];
    case "board":
      return ["board", boardEventText(entry.event ?? {})];
    default:
      return ["board", String(entry.kind)];
  }
}

/** Which history entries are new to this page: the server's run (`boot`) and the last
 * `seq` shown, so a reconnect shows each entry once. */
export class HistoryCursor {
  constructor() {
    this.boot = null;
    this.seq = 0;
  }

  /** The entries of one history message not shown yet, oldest first. */
  fresh(message) {
    if (message.boot !== this.boot) {
      this.boot = message.boot;
      this.seq = 0;
    }
    const entries = (message.events ?? []).filter((entry) => entry.seq > this.seq);
    for (const entry of entries) this.seq = Math.max(this.seq, entry.seq);
    return entries;
  }
}

/** The entry for an unsolicited frame from the board ({"type": "event", "kind": ...}). */
export function boardEventText(event) {
  if (event.message) return event.message; // the server's own words (estop_latched, …)
  const names = { fault_pin: "motor driver fault pin", uart_error: "UART error on the board" };
  const name = names[event.kind] ?? event.kind ?? "event";
  const detail = event.result ? ` (${event.result})` : "";
  return `Board: ${name}${detail}`;
}
