// Watching a running drive from the dashboard, read-only: the server copies to this socket what the
// participant's socket is sent (frames, actions, questions, answers, the end) and refuses anything sent
// back, so this view sends nothing after its token. On a multi-instance deployment the drive may run on
// another instance than the one this socket reached: the server says so (other_instance) and, since the
// proxy routes round robin, the view tries again a few times before telling the researcher.
import { type Frame, FrameKind, type ServerMessage, authMessage, parseFrame, parseServerMessage } from "../drive/protocol";
import { decodeImage, draw } from "../drive/picture";
import { h } from "../ui/dom";

const OTHER_INSTANCE_TRIES = 6;
const RETRY_MS = 1000;

/** The watch socket's URL on the page's own server. */
export function watchUrl(origin: string, episodeId: string): string {
  const url = new URL(`/api/v1/admin/episodes/${episodeId}/watch`, origin);
  url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
  return url.toString();
}

/** What the researcher reads when the watch socket closes with ``code`` and ``reason``. */
export function closeText(code: number, reason: string): string {
  const [name = "", ...rest] = reason.split(": ");
  const detail = rest.join(": ");
  if (code === 1000) return "The drive has ended.";
  if (name === "other_instance") return `This drive runs on another server instance: ${detail}`;
  if (name === "not_running") return `Not running: ${detail}`;
  if (code === 4401) return "The admin token was not accepted.";
  return detail || `The view closed (${code}).`;
}

export class LiveWatch {
  readonly element: HTMLElement;
  private readonly canvas = h("canvas", { class: "replay-canvas", "aria-label": "The participant's view, live" });
  private readonly state = h("p", { class: "watch-state", role: "status" }, "Connecting…");
  private readonly events = h("ol", { class: "watch-events" });
  private socket: WebSocket | null = null;
  private tries = 0;
  private closed = false;
  private frames = 0;
  private drawing = 0;

  constructor(
    private readonly token: string,
    readonly episodeId: string,
    onClose: () => void,
  ) {
    const close = h("button", { type: "button", class: "secondary" }, "Stop watching");
    close.addEventListener("click", () => {
      this.stop();
      onClose();
    });
    this.element = h(
      "section",
      { class: "panel watch", id: "watch", "aria-labelledby": "watch-heading", "data-episode": episodeId },
      h("div", { class: "admin-bar" }, h("h2", { id: "watch-heading" }, `Watching drive ${episodeId} live (read-only)`), close),
      this.state,
      this.canvas,
      h("h3", {}, "What the participant was sent"),
      this.events,
    );
  }

  open(): void {
    this.tries += 1;
    const socket = new WebSocket(watchUrl(window.location.origin, this.episodeId));
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.addEventListener("open", () => socket.send(JSON.stringify(authMessage(this.token))));
    socket.addEventListener("message", (event: MessageEvent<string | ArrayBuffer>) => {
      if (typeof event.data === "string") this.onText(parseServerMessage(event.data));
      else void this.onFrame(parseFrame(event.data));
    });
    socket.addEventListener("close", (event) => this.onClose(event.code, event.reason));
  }

  stop(): void {
    this.closed = true;
    this.socket?.close(1000);
  }

  private note(text: string): void {
    this.events.append(h("li", {}, text));
    while (this.events.childElementCount > 50) this.events.firstElementChild?.remove();
  }

  private onText(message: ServerMessage): void {
    switch (message.type) {
      case "hello":
        this.state.textContent = `Watching: ${message.page_id}, ${message.t_s.toFixed(1)} s of ${message.duration_s} s.`;
        break;
      case "action":
        this.note(`t = ${message.t_s.toFixed(1)} s: ${message.label}`);
        break;
      case "query":
        this.note(`Question ${message.query_id}: left “${message.left.label}” or right “${message.right.label}”`);
        break;
      case "answer_ack":
        this.note(`Answered ${message.query_id}: ${message.side}`);
        break;
      case "query_timeout":
        this.note(`Question ${message.query_id} timed out`);
        break;
      case "episode_end":
        this.note(`End: ${message.reason} (${message.summary.answered} of ${message.summary.questions} questions answered)`);
        break;
      case "error":
        break; // only ever a refusal of something this view sent (it sends nothing but its token)
    }
  }

  private async onFrame(frame: Frame): Promise<void> {
    if (frame.kind !== FrameKind.live && frame.kind !== FrameKind.still) return; // previews: the question notes say it
    const ticket = ++this.drawing;
    const picture = await decodeImage(frame.image);
    if (ticket !== this.drawing) return;
    draw(this.canvas, picture);
    this.frames += 1;
    this.canvas.dataset.frames = String(this.frames);
  }

  private onClose(code: number, reason: string): void {
    if (this.closed) return;
    if (reason.startsWith("other_instance") && this.tries < OTHER_INSTANCE_TRIES) {
      this.state.textContent = `The drive runs on another server instance; trying again (${this.tries} of ${OTHER_INSTANCE_TRIES})…`;
      window.setTimeout(() => this.open(), RETRY_MS);
      return;
    }
    this.state.textContent = closeText(code, reason);
  }
}
