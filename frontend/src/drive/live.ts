// The live drive view over the episode WebSocket (messages in ./protocol.ts, the server's side in
// backend/server/episodes/runner.py): the stream drawn on a canvas at 15 frames per simulated second from a
// small playout buffer (or as the frames arrive: the PLAYOUT_KEY switch), time left, the car's speed and its last action; when the car asks, both options with
// their labels and preview clips side by side, answered by click or the left/right arrow keys with the time
// to answer; a lost connection says so, reconnects by itself and resumes the drive where the server left it.
//
// Three parts, composed here: the screen (./screen.ts: bar, stream canvas, status line, the frame clock), the
// question panel (./query.ts) and the connection (./connection.ts: socket, close actions, reconnection). This
// module reads the server's messages and tells each part what happened.
import { eventId } from "../participant/events";
import type { DriveContext, DriveView } from "./boundary";
import { type ConnectionHandlers, type SocketLike, StreamConnection } from "./connection";
import { type Picture, decodeImage } from "./picture";
import {
  FrameKind,
  type HelloMessage,
  ProtocolError,
  type ServerMessage,
  parseFrame,
  parseServerMessage,
  startMessage,
  streamUrl,
} from "./protocol";
import { QueryPanel } from "./query";
import { DriveScreen, type PlayoutMode } from "./screen";
import { type TimingKind, driveTimings, timingNow } from "./timings";

export type { Picture } from "./picture";
export type { SocketLike } from "./connection";

export interface LiveOptions {
  socket?: (url: string) => SocketLike;
  origin?: string;
  /** Wall clock for response times [ms since the epoch]. */
  now?: () => number;
  decode?: (image: Blob) => Promise<Picture>;
  /** Waits before reconnection attempts 1, 2, ... (the last repeats) [ms]. */
  reconnectDelaysMs?: number[];
  previewFps?: number;
  /** How live frames are shown (default: playoutMode()). */
  playout?: PlayoutMode;
}

const DEFAULT_DELAYS_MS = [500, 1000, 2000, 4000, 5000];

/** The storage key that switches the drive view to drawing frames on arrival (the network bench's "before"). */
export const PLAYOUT_KEY = "interject.drive.playout";

/** "arrival" where localStorage says so, else "buffer" (the steady clock). */
export function playoutMode(): PlayoutMode {
  try {
    return window.localStorage.getItem(PLAYOUT_KEY) === "arrival" ? "arrival" : "buffer";
  } catch {
    return "buffer"; // storage refused (privacy settings): the default
  }
}

export function liveDriveView(context: DriveContext, options: LiveOptions = {}): DriveView {
  const { page, token, hooks } = context;
  const connect = options.socket ?? ((url: string) => new WebSocket(url) as SocketLike);
  const origin = options.origin ?? window.location.origin;
  const now = options.now ?? (() => Date.now());
  const decode = options.decode ?? decodeImage;

  let hello: HelloMessage | null = null;
  let wantStart = false;
  let mime = "image/png";
  let resolveResumable: (value: boolean) => void = () => undefined;
  const resumable = new Promise<boolean>((resolve) => (resolveResumable = resolve));

  const timings = driveTimings();
  const mark = (kind: TimingKind, queryId: string): void => timings.mark({ kind, t: timingNow(), run: 0, queryId });
  const view = new DriveScreen(page.episode_id, page.duration_s, decode, options.playout ?? playoutMode(), timings);
  const panel = new QueryPanel(page.episode_id, {
    now,
    decode,
    mark,
    previewMs: 1000 / (options.previewFps ?? 15),
    send: (answer) => stream.send(answer),
    setState: (text) => view.setState(text),
    setAsking: (asking) => view.setAsking(asking),
  });
  view.append(panel.element);

  const onHello = (message: HelloMessage): void => {
    const first = hello === null;
    hello = message;
    mime = message.frame.mime_type;
    view.hello(message);
    const attempts = stream.reconnected();
    if (attempts > 0) {
      stream.send({ type: "event", event_id: eventId(), kind: "reconnect", client_time_ms: now(), detail: { attempts } });
      hooks.notice(null);
    }
    if (first) resolveResumable(message.step > 0 || message.t_s > 0);
    if (wantStart) {
      stream.send(startMessage());
      view.setState("Driving.");
    } else {
      view.setState("Connected. The drive starts after the countdown.");
    }
  };

  const onMessage = (message: ServerMessage): void => {
    switch (message.type) {
      case "hello":
        onHello(message);
        return;
      case "action":
        view.action(message.label, message.t_s, message.speed_m_s);
        if (panel.isAnswered()) panel.close();
        return;
      case "query":
        view.endRun(); // the server waits for the answer: the frames queued before it play out
        mark("query", message.query_id);
        panel.open(message);
        return;
      case "answer_ack":
        mark("ack", message.query_id);
        if (panel.isOpen(message.query_id)) panel.close();
        return;
      case "query_timeout":
        if (panel.isOpen(message.query_id)) panel.close();
        hooks.notice("No answer came in time, so the car decided by itself.");
        return;
      case "error":
        if (panel.isAnswered() && message.status === 409) panel.close();
        hooks.notice(message.detail);
        return;
      case "episode_end":
        view.endRun();
        stream.finish();
        panel.close();
        view.showOverlay(null);
        view.setState(
          `The drive is over: ${message.summary.questions} question${message.summary.questions === 1 ? "" : "s"} asked.`,
        );
        void view.played().then(() => hooks.ended()); // the last frames still queued play before the page moves on
        return;
    }
  };

  const handlers: ConnectionHandlers = {
    received(data) {
      try {
        if (typeof data === "string") onMessage(parseServerMessage(data));
        else {
          const frame = parseFrame(data, mime);
          if (frame.kind === FrameKind.live || frame.kind === FrameKind.still) view.frame(frame);
          else panel.preview(frame);
        }
      } catch (error) {
        if (!(error instanceof ProtocolError)) throw error;
        hooks.notice(`The drive could not be shown (${error.message}).`);
      }
    },
    reconnecting(attempt) {
      view.showOverlay(`Connection lost. Reconnecting (attempt ${attempt})…`);
      view.setState("The connection to the car was lost. Reconnecting by itself; the drive resumes where it stopped.");
    },
    closed(action, event) {
      switch (action) {
        case "done":
        case "ended_elsewhere":
        case "session_lost":
          stream.finish();
          panel.close();
          hooks.ended();
          return;
        case "taken_over":
          view.showOverlay("This drive continues in another window.");
          view.setState("This drive was opened in another window or tab, which now shows it.");
          hooks.notice("This drive was opened in another window or tab. Reload this page to continue here.");
          return;
        case "fatal":
          view.showOverlay("The drive cannot be shown.");
          hooks.notice(`The drive cannot be shown: ${event.reason || `connection closed (${event.code})`}.`);
          return;
      }
    },
  };
  const stream = new StreamConnection(
    streamUrl(origin, page.episode_id),
    token,
    connect,
    options.reconnectDelaysMs ?? DEFAULT_DELAYS_MS,
    handlers,
  );
  stream.open();

  return {
    element: view.element,
    resumable,
    start() {
      wantStart = true;
      if (hello !== null && stream.send(startMessage())) view.setState("Driving.");
      else view.setState("Connecting to the car…");
    },
    destroy() {
      panel.destroy();
      view.destroy();
      stream.destroy("page_left");
      resolveResumable(false);
    },
  };
}
