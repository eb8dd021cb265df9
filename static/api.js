// HTTP and WebSocket access to the p3dx-web server: token handling, JSON calls,
// and a WebSocket that reconnects by itself with exponential backoff.

const TOKEN_KEY = "p3dx-token";

/** The access token: from `?token=` in the page URL (then kept in sessionStorage), or stored. */
export function accessToken() {
  const fromUrl = new URLSearchParams(window.location.search).get("token");
  if (fromUrl) {
    sessionStorage.setItem(TOKEN_KEY, fromUrl);
    return fromUrl;
  }
  return sessionStorage.getItem(TOKEN_KEY);
}

/** The result of one API call: HTTP status, parsed JSON body (or null), and ok flag. */
export class ApiResult {
  constructor(status, body) {
    this.status = status;
    this.body = body;
    this.ok = status >= 200 && status < 300;
  }
}

/** Call the API with a JSON body; never throws (a network failure gives status 0). */
export async function callApi(method, path, body) {
  const headers = {};
  const token = accessToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  try {
    const response = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      cache: "no-store",
    });
    let parsed = null;
    try {
      parsed = await response.json();
    } catch {
      parsed = null;
    }
    return new ApiResult(response.status, parsed);
  } catch (error) {
    return new ApiResult(0, { detail: `server unreachable (${error.message})` });
  }
}

/** A ws:// URL for a server path, carrying the token as `?token=` when there is one. */
export function webSocketUrl(path) {
  const scheme = window.location.protocol === "https:" ? "wss:" : "ws:";
  const url = new URL(`${scheme}//${window.location.host}${path}`);
  const token = accessToken();
  if (token) url.searchParams.set("token", token);
  return url.toString();
}

/** Human-readable text for an API result: the firmware result name, or the error detail. */
export function describeResult(result) {
  const body = result.body ?? {};
  if (typeof body.result === "string") {
    // Refused by the server before the wire: its reason says what to do instead.
    return body.sent === false && body.detail ? `${body.result}: ${body.detail}` : body.result;
  }
  if (result.status === 0) return body.detail;
  const detail = body.detail ?? body.message;
  if (Array.isArray(detail)) {
    return detail.map((d) => `${(d.loc ?? []).slice(1).join(".")}: ${d.msg}`).join("; ");
  }
  if (typeof detail === "string") return `HTTP ${result.status}: ${detail}`;
  if (detail && typeof detail === "object") {
    return detail.result ?? detail.message ?? JSON.stringify(detail);
  }
  return `HTTP ${result.status}`;
}

/** A WebSocket that reconnects with backoff (0.25 s doubling to 4 s) and reports open/close.
 * With `start: false` it connects only when start() is called; after stop() it never
 * reconnects (a replaying server refuses /ws/teleop by design). */
export class ReconnectingSocket {
  constructor(path, { onMessage, onOpen, onClose, start = true } = {}) {
    this.path = path;
    this.onMessage = onMessage ?? (() => {});
    this.onOpen = onOpen ?? (() => {});
    this.onClose = onClose ?? (() => {});
    this.delayMs = 250;
    this.socket = null;
    this.started = false;
    this.stopped = false;
    if (start) this.start();
  }

  /** Close for good: no reconnect, ever. */
  stop() {
    this.stopped = true;
    const socket = this.socket;
    this.socket = null;
    if (socket !== null && socket.readyState <= WebSocket.OPEN) socket.close();
  }

  /** Connect (once; later calls do nothing). */
  start() {
    if (this.started) return;
    this.started = true;
    this.connect();
  }

  /** True when the socket is open and messages can be sent. */
  get isOpen() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  connect() {
    if (this.stopped) return;
    const socket = new WebSocket(webSocketUrl(this.path));
    this.socket = socket;
    socket.onopen = () => {
      this.delayMs = 250;
      this.onOpen();
    };
    socket.onmessage = (event) => {
      let message;
      try {
        message = JSON.parse(event.data);
      } catch {
        return;
      }
      this.onMessage(message);
    };
    socket.onclose = () => {
      if (this.socket !== socket || this.stopped) return;
      this.onClose();
      setTimeout(() => this.connect(), this.delayMs);
      this.delayMs = Math.min(this.delayMs * 2, 4000);
    };
  }

  /** Send one JSON message; returns false (and sends nothing) when not open. */
  send(message) {
    if (!this.isOpen) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }
}
