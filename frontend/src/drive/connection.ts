// The episode's WebSocket and its reconnection: authenticate on open, hand every message on, and when the
// socket closes do what its close code and reason say (./protocol.ts closeAction): reconnect after a growing
// wait (not while the browser knows it is offline), or tell the view why the drive stops here.
import { type ClientMessage, type CloseAction, authMessage, closeAction } from "./protocol";

/** The part of WebSocket the view uses (tests pass a fake). */
export interface SocketLike {
  binaryType: BinaryType;
  readonly readyState: number;
  send(data: string): void;
  close(code?: number, reason?: string): void;
  onopen: ((event: Event) => void) | null;
  onmessage: ((event: MessageEvent) => void) | null;
  onclose: ((event: CloseEvent) => void) | null;
  onerror: ((event: Event) => void) | null;
}

export const OPEN = 1;

export interface ConnectionHandlers {
  /** A message from the server: JSON text or a binary frame. */
  received(data: string | ArrayBuffer): void;
  /** The socket was lost and attempt ``attempt`` (1, 2, ...) comes after a wait. */
  reconnecting(attempt: number): void;
  /** The socket closed for a reason that no reconnection mends (``reconnect`` never comes here). */
  closed(action: Exclude<CloseAction, "reconnect">, event: CloseEvent): void;
}

export class StreamConnection {
  private socket: SocketLike | null = null;
  private attempts = 0;
  private reconnectTimer: number | null = null;
  private finished = false;
  private readonly onOnline = (): void => {
    if (this.reconnectTimer !== null) {
      window.clearTimeout(this.reconnectTimer);
      this.reconnectTimer = null;
      this.open();
    }
  };
  // An open socket can stall for minutes after the network goes (nothing arrives, nothing fails): when the
  // browser knows it is offline, give the socket up at once, say so, and reconnect when it is back.
  private readonly onOffline = (): void => {
    const ws = this.socket;
    if (this.finished || ws === null) return;
    this.socket = null;
    if (ws.readyState <= OPEN) ws.close(1000, "offline");
    this.reconnectLater();
  };

  /** ``delaysMs``: waits before reconnection attempts 1, 2, ... (the last repeats). */
  constructor(
    private readonly url: string,
    private readonly token: string,
    private readonly connect: (url: string) => SocketLike,
    private readonly delaysMs: number[],
    private readonly handlers: ConnectionHandlers,
  ) {
    window.addEventListener("online", this.onOnline);
    window.addEventListener("offline", this.onOffline);
  }

  /** Sends ``message`` if the socket is open; false if it is not. */
  send(message: ClientMessage): boolean {
    if (this.socket === null || this.socket.readyState !== OPEN) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }

  /** The attempts it took to get the stream back (0 on a first connection), counting again from 0. */
  reconnected(): number {
    const attempts = this.attempts;
    this.attempts = 0;
    return attempts;
  }

  open(): void {
    if (this.finished) return;
    const ws = this.connect(this.url);
    this.socket = ws;
    ws.binaryType = "arraybuffer";
    ws.onopen = () => {
      ws.send(JSON.stringify(authMessage(this.token)));
    };
    ws.onmessage = (event: MessageEvent) => {
      if (this.socket !== ws) return;
      if (typeof event.data === "string" || event.data instanceof ArrayBuffer) this.handlers.received(event.data);
    };
    ws.onerror = () => undefined; // the close event that follows says what to do
    ws.onclose = (event: CloseEvent) => {
      if (this.socket !== ws) return;
      this.socket = null;
      if (this.finished) return;
      const action = closeAction(event.code, event.reason);
      if (action === "reconnect") this.reconnectLater();
      else this.handlers.closed(action, event);
    };
  }

  /** The drive is over: no reconnection from now on (the socket the server closes is let go). */
  finish(): void {
    this.finished = true;
  }

  /** The page goes away: close the socket and stop every timer and listener. */
  destroy(reason: string): void {
    this.finished = true;
    if (this.reconnectTimer !== null) window.clearTimeout(this.reconnectTimer);
    window.removeEventListener("online", this.onOnline);
    window.removeEventListener("offline", this.onOffline);
    const ws = this.socket;
    this.socket = null;
    if (ws !== null && ws.readyState <= OPEN) ws.close(1000, reason);
  }

  private reconnectLater(): void {
    if (this.finished || this.reconnectTimer !== null) return;
    const delay = this.delaysMs[Math.min(this.attempts, this.delaysMs.length - 1)] ?? 1000;
    this.attempts += 1;
    this.handlers.reconnecting(this.attempts);
    const retry = (): void => {
      // While the browser says it is offline a try cannot succeed: wait (the "online" event opens at once).
      this.reconnectTimer = navigator.onLine === false ? window.setTimeout(retry, delay) : null;
      if (this.reconnectTimer === null) this.open();
    };
    this.reconnectTimer = window.setTimeout(retry, delay);
  }
}
