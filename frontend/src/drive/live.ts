// The live drive view over the episode WebSocket (messages in ./protocol.ts, the server's side in
// backend/server/episodes/runner.py): the stream drawn on a canvas as its frames arrive (15 per simulated
// second, paced by the server), time left, the car's speed and its last action; when the car asks, both options with
// their labels and preview clips side by side, answered by click or the left/right arrow keys with the time
// to answer; a lost connection says so, reconnects by itself and resumes the drive where the server left it.
import { eventId } from "../participant/events";
import { h } from "../ui/dom";
import type { DriveContext, DriveView } from "./boundary";
import { outcomeText, speedText } from "./labels";
import {
  type AnswerMessage,
  type ClientMessage,
  type Frame,
  FrameKind,
  type HelloMessage,
  ProtocolError,
  type QueryMessage,
  type ServerMessage,
  type Side,
  answerMessage,
  authMessage,
  closeAction,
  parseFrame,
  parseServerMessage,
  startMessage,
  streamUrl,
} from "./protocol";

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

export type Picture = CanvasImageSource & { width: number; height: number };

export interface LiveOptions {
  socket?: (url: string) => SocketLike;
  origin?: string;
  /** Wall clock for response times [ms since the epoch]. */
  now?: () => number;
  decode?: (image: Blob) => Promise<Picture>;
  /** Waits before reconnection attempts 1, 2, ... (the last repeats) [ms]. */
  reconnectDelaysMs?: number[];
  previewFps?: number;
}

const OPEN = 1;
const DEFAULT_DELAYS_MS = [500, 1000, 2000, 4000, 5000];

async function decodeImage(image: Blob): Promise<Picture> {
  if (typeof createImageBitmap === "function") return createImageBitmap(image);
  const url = URL.createObjectURL(image);
  try {
    const element = new Image();
    element.src = url;
    await element.decode();
    return element;
  } finally {
    URL.revokeObjectURL(url);
  }
}

function draw(canvas: HTMLCanvasElement, picture: Picture): void {
  if (canvas.width !== picture.width || canvas.height !== picture.height) {
    canvas.width = picture.width;
    canvas.height = picture.height;
  }
  canvas.getContext("2d")?.drawImage(picture, 0, 0);
}

interface OpenQuery {
  message: QueryMessage;
  previews: Record<Side, Picture[]>;
  expected: Record<Side, number>;
  shownAt: number | null;
  answer: AnswerMessage | null;
}

interface OptionView {
  button: HTMLButtonElement;
  canvas: HTMLCanvasElement;
  label: HTMLElement;
  outcome: HTMLElement;
}

export function liveDriveView(context: DriveContext, options: LiveOptions = {}): DriveView {
  const { page, token, hooks } = context;
  const connect = options.socket ?? ((url: string) => new WebSocket(url) as SocketLike);
  const origin = options.origin ?? window.location.origin;
  const now = options.now ?? (() => Date.now());
  const decode = options.decode ?? decodeImage;
  const delays = options.reconnectDelaysMs ?? DEFAULT_DELAYS_MS;
  const previewMs = 1000 / (options.previewFps ?? 15);

  // ---- the view ---------------------------------------------------------------------------------------
  const canvas = h("canvas", {
    class: "drive-canvas",
    width: 600,
    height: 150,
    role: "img",
    "aria-label": "Live view of the drive from above: your car is the green one",
  });
  const overlay = h("div", { class: "drive-overlay", hidden: true });
  const timeLeft = h("span", { class: "drive-time" });
  const speed = h("span", { class: "drive-speed" });
  const lastAction = h("span", { class: "drive-action" });
  const state = h("p", { class: "drive-state", role: "status", "aria-live": "polite" }, "Connecting to the car…");
  const option = (side: Side): OptionView => {
    const preview = h("canvas", { class: "preview-canvas", width: 600, height: 150, "aria-hidden": "true" });
    const label = h("span", { class: "option-label" });
    const outcome = h("span", { class: "option-outcome" });
    const key = side === "left" ? "←" : "→";
    const button = h(
      "button",
      { type: "button", class: `option option-${side}`, "data-side": side, disabled: true },
      preview,
      label,
      outcome,
      h("span", { class: "option-key" }, h("kbd", {}, key), side === "left" ? " left arrow" : " right arrow"),
    );
    return { button, canvas: preview, label, outcome };
  };
  const sides: Record<Side, OptionView> = { left: option("left"), right: option("right") };
  const queryTitle = h("h2", { id: `query-title-${page.episode_id}` }, "Which do you prefer?");
  const queryNote = h("p", { class: "query-note", "aria-live": "polite" });
  const queryPanel = h(
    "section",
    { class: "query", hidden: true, "aria-labelledby": queryTitle.id },
    queryTitle,
    queryNote,
    h("div", { class: "query-options" }, sides.left.button, sides.right.button),
  );
  const element = h(
    "div",
    { class: "drive-host", "data-episode": page.episode_id },
    h("div", { class: "drive-bar" }, timeLeft, speed, lastAction),
    h("div", { class: "drive-stage" }, canvas, overlay),
    state,
    queryPanel,
  );

  // ---- state ------------------------------------------------------------------------------------------
  let socket: SocketLike | null = null;
  let hello: HelloMessage | null = null;
  let wantStart = false;
  let stopped = false;
  let ended = false;
  let attempts = 0;
  let reconnectTimer: number | null = null;
  let previewTimer: number | null = null;
  let mime = "image/png";
  let duration = page.duration_s;
  let stepTime = 0;
  let query: OpenQuery | null = null;
  const shownAt = new Map<string, number>();
  let drawing: Promise<void> = Promise.resolve();
  let latestLive = 0;
  let resolveResumable: (value: boolean) => void = () => undefined;
  const resumable = new Promise<boolean>((resolve) => (resolveResumable = resolve));

  const setState = (text: string): void => {
    state.textContent = text;
  };
  const showOverlay = (text: string | null): void => {
    overlay.hidden = text === null;
    overlay.textContent = text ?? "";
  };
  const showSpeed = (speedMS: number): void => {
    speed.textContent = `Speed: ${speedText(speedMS)}`;
  };
  const showTime = (t: number): void => {
    const left = Math.max(0, Math.ceil(duration - t - 1e-6));
    timeLeft.textContent = `Time left: ${left} s`;
  };
  const send = (message: ClientMessage): boolean => {
    if (socket === null || socket.readyState !== OPEN) return false;
    socket.send(JSON.stringify(message));
    return true;
  };

  // ---- frames -----------------------------------------------------------------------------------------
  const onFrame = (frame: Frame): void => {
    if (frame.kind === FrameKind.live || frame.kind === FrameKind.still) {
      const order = (latestLive += 1);
      const picture = decode(frame.image);
      drawing = drawing
        .then(() => picture)
        .then((decoded) => {
          if (order === latestLive || frame.kind === FrameKind.live) draw(canvas, decoded);
        })
        .catch(() => undefined);
      if (frame.kind === FrameKind.live) showTime(stepTime + (frame.index + 1) / (hello?.frame.rate_hz ?? 15));
      return;
    }
    const side: Side = frame.kind === FrameKind.preview_left ? "left" : "right";
    const current = query;
    if (current === null || frame.step !== current.message.step) return;
    void decode(frame.image).then((picture) => {
      if (query !== current) return;
      current.previews[side][frame.index] = picture;
      maybeShow(current);
    });
  };

  // ---- questions --------------------------------------------------------------------------------------
  const stopPreviews = (): void => {
    if (previewTimer !== null) window.clearInterval(previewTimer);
    previewTimer = null;
  };

  const playPreviews = (current: OpenQuery): void => {
    stopPreviews();
    let tick = 0;
    const longest = Math.max(current.expected.left, current.expected.right, 1);
    const hold = Math.round(500 / previewMs); // rest on the last frame before the clip starts again
    const show = (): void => {
      const index = Math.min(tick % (longest + hold), longest - 1);
      for (const side of ["left", "right"] as const) {
        const frames = current.previews[side];
        const picture = frames[Math.min(index, frames.length - 1)];
        if (picture) draw(sides[side].canvas, picture);
      }
      tick += 1;
    };
    show();
    previewTimer = window.setInterval(show, previewMs);
  };

  const maybeShow = (current: OpenQuery): void => {
    if (current.shownAt !== null) return;
    for (const side of ["left", "right"] as const) {
      const frames = current.previews[side];
      for (let index = 0; index < current.expected[side]; index += 1) if (!frames[index]) return;
    }
    const id = current.message.query_id;
    current.shownAt = shownAt.get(id) ?? now();
    shownAt.set(id, current.shownAt);
    for (const side of ["left", "right"] as const) sides[side].button.disabled = false;
    queryNote.textContent = "Click the option you prefer, or press the left or right arrow key.";
    setState("The car is asking you a question. The drive continues after your answer.");
    playPreviews(current);
    if (current.answer !== null) send(current.answer);
  };

  const openQuery = (message: QueryMessage): void => {
    const previous = query;
    query = {
      message,
      previews: { left: [], right: [] },
      expected: { left: message.left.preview_frames, right: message.right.preview_frames },
      shownAt: null,
      // The same question again after a reconnection: the answer already given is sent again (a no-op if stored).
      answer: previous?.message.query_id === message.query_id ? previous.answer : null,
    };
    for (const side of ["left", "right"] as const) {
      const view = sides[side];
      view.label.textContent = message[side].label;
      view.outcome.textContent = outcomeText(message[side].outcome);
      const name = `${side === "left" ? "Left" : "Right"} option: ${message[side].label}`;
      view.button.setAttribute("aria-label", `${name}. ${view.outcome.textContent}`);
      view.button.removeAttribute("aria-pressed");
      view.button.disabled = true;
    }
    queryNote.textContent = "Loading the two options…";
    queryPanel.hidden = false;
    element.classList.add("asking");
    queryPanel.scrollIntoView?.({ block: "nearest" });
    setState("The car is asking you a question.");
    maybeShow(query);
  };

  const closeQuery = (): void => {
    stopPreviews();
    query = null;
    queryPanel.hidden = true;
    element.classList.remove("asking");
    setState("Driving.");
  };

  const pick = (side: Side): void => {
    const current = query;
    if (current === null || current.shownAt === null || current.answer !== null) return;
    current.answer = answerMessage(current.message.query_id, side, current.shownAt, now());
    sides[side].button.setAttribute("aria-pressed", "true");
    for (const other of ["left", "right"] as const) sides[other].button.disabled = true;
    queryNote.textContent = `You chose: ${current.message[side].label}. Sending…`;
    send(current.answer);
  };
  sides.left.button.addEventListener("click", () => pick("left"));
  sides.right.button.addEventListener("click", () => pick("right"));
  const onKey = (event: KeyboardEvent): void => {
    if (query === null || event.altKey || event.ctrlKey || event.metaKey) return;
    if (event.key === "ArrowLeft" || event.key === "ArrowRight") {
      event.preventDefault();
      pick(event.key === "ArrowLeft" ? "left" : "right");
    }
  };
  document.addEventListener("keydown", onKey);

  // ---- messages ---------------------------------------------------------------------------------------
  const onMessage = (message: ServerMessage): void => {
    switch (message.type) {
      case "hello": {
        const first = hello === null;
        hello = message;
        mime = message.frame.mime_type;
        duration = message.duration_s;
        stepTime = message.t_s;
        canvas.width = message.frame.width;
        canvas.height = message.frame.height;
        showTime(message.t_s);
        showSpeed(message.speed_m_s);
        showOverlay(null);
        if (attempts > 0) {
          send({ type: "event", event_id: eventId(), kind: "reconnect", client_time_ms: now(), detail: { attempts } });
          hooks.notice(null);
        }
        attempts = 0;
        if (first) resolveResumable(message.step > 0 || message.t_s > 0);
        if (wantStart) {
          send(startMessage());
          setState("Driving.");
        } else {
          setState("Connected. The drive starts after the countdown.");
        }
        return;
      }
      case "action":
        stepTime = message.t_s;
        lastAction.textContent = `The car: ${message.label}`;
        showSpeed(message.speed_m_s);
        if (query !== null && query.answer !== null) closeQuery();
        return;
      case "query":
        openQuery(message);
        return;
      case "answer_ack":
        if (query !== null && query.message.query_id === message.query_id) closeQuery();
        return;
      case "query_timeout":
        if (query !== null && query.message.query_id === message.query_id) closeQuery();
        hooks.notice("No answer came in time, so the car decided by itself.");
        return;
      case "error":
        if (query !== null && query.answer !== null && message.status === 409) closeQuery();
        hooks.notice(message.detail);
        return;
      case "episode_end":
        ended = true;
        closeQuery();
        showOverlay(null);
        setState(
          `The drive is over: ${message.summary.questions} question${message.summary.questions === 1 ? "" : "s"} asked.`,
        );
        hooks.ended();
        return;
    }
  };

  // ---- the connection ---------------------------------------------------------------------------------
  const offline = (): boolean => navigator.onLine === false;
  const reconnectLater = (): void => {
    if (stopped || ended || reconnectTimer !== null) return;
    const delay = delays[Math.min(attempts, delays.length - 1)] ?? 1000;
    attempts += 1;
    showOverlay(`Connection lost. Reconnecting (attempt ${attempts})…`);
    setState("The connection to the car was lost. Reconnecting by itself; the drive resumes where it stopped.");
    const retry = (): void => {
      // While the browser says it is offline a try cannot succeed: wait (the "online" event opens at once).
      reconnectTimer = offline() ? window.setTimeout(retry, delay) : null;
      if (reconnectTimer === null) open();
    };
    reconnectTimer = window.setTimeout(retry, delay);
  };

  const open = (): void => {
    if (stopped || ended) return;
    const ws = connect(streamUrl(origin, page.episode_id));
    socket = ws;
    ws.binaryType = "arraybuffer";
    ws.onopen = () => {
      ws.send(JSON.stringify(authMessage(token)));
    };
    ws.onmessage = (event: MessageEvent) => {
      if (socket !== ws) return;
      try {
        if (typeof event.data === "string") onMessage(parseServerMessage(event.data));
        else if (event.data instanceof ArrayBuffer) onFrame(parseFrame(event.data, mime));
      } catch (error) {
        if (!(error instanceof ProtocolError)) throw error;
        hooks.notice(`The drive could not be shown (${error.message}).`);
      }
    };
    ws.onerror = () => undefined; // the close event that follows says what to do
    ws.onclose = (event: CloseEvent) => {
      if (socket !== ws) return;
      socket = null;
      if (stopped || ended) return;
      switch (closeAction(event.code, event.reason)) {
        case "done":
        case "ended_elsewhere":
        case "session_lost":
          ended = true;
          closeQuery();
          hooks.ended();
          return;
        case "taken_over":
          showOverlay("This drive continues in another window.");
          setState("This drive was opened in another window or tab, which now shows it.");
          hooks.notice("This drive was opened in another window or tab. Reload this page to continue here.");
          return;
        case "fatal":
          showOverlay("The drive cannot be shown.");
          hooks.notice(`The drive cannot be shown: ${event.reason || `connection closed (${event.code})`}.`);
          return;
        case "reconnect":
          reconnectLater();
          return;
      }
    };
  };

  const onOnline = (): void => {
    if (reconnectTimer !== null) {
      window.clearTimeout(reconnectTimer);
      reconnectTimer = null;
      open();
    }
  };
  // An open socket can stall for minutes after the network goes (nothing arrives, nothing fails): when the
  // browser knows it is offline, give the socket up at once, say so, and reconnect when it is back.
  const onOffline = (): void => {
    const ws = socket;
    if (stopped || ended || ws === null) return;
    socket = null;
    if (ws.readyState <= OPEN) ws.close(1000, "offline");
    reconnectLater();
  };
  window.addEventListener("online", onOnline);
  window.addEventListener("offline", onOffline);
  showTime(0);
  open();

  return {
    element,
    resumable,
    start() {
      wantStart = true;
      if (hello !== null && send(startMessage())) setState("Driving.");
      else setState("Connecting to the car…");
    },
    destroy() {
      stopped = true;
      stopPreviews();
      if (reconnectTimer !== null) window.clearTimeout(reconnectTimer);
      document.removeEventListener("keydown", onKey);
      window.removeEventListener("online", onOnline);
      window.removeEventListener("offline", onOffline);
      const ws = socket;
      socket = null;
      if (ws !== null && ws.readyState <= OPEN) ws.close(1000, "page_left");
      resolveResumable(false);
    },
  };
}
