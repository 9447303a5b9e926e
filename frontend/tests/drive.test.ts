// The episode WebSocket's message handling: frames and messages as the server sends them (see
// backend/server/ws/messages.py), and the live drive view against a fake socket.
import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { createApi } from "../src/api/client";
import type { EpisodePage } from "../src/api/types";
import type { DriveContext } from "../src/drive/boundary";
import { type LiveOptions, PLAYOUT_KEY, type Picture, type SocketLike, liveDriveView, playoutMode } from "../src/drive/live";
import {
  PROTOCOL_VERSION,
  FrameKind,
  ProtocolError,
  answerMessage,
  closeAction,
  parseFrame,
  parseServerMessage,
  streamUrl,
} from "../src/drive/protocol";
import { BASE, PAGES } from "./fixtures";

const PAGE = PAGES[3] as EpisodePage;

/** A binary frame as the server packs it (FrameHeader.pack): big-endian header, then the image bytes. */
function frame(kind: number, index: number, step: number, sub = 0, image = [137, 80, 78, 71]): ArrayBuffer {
  const buffer = new ArrayBuffer(12 + image.length);
  const view = new DataView(buffer);
  view.setUint8(0, PROTOCOL_VERSION);
  view.setUint8(1, kind);
  view.setUint16(2, index);
  view.setUint32(4, step);
  view.setUint16(8, sub);
  view.setUint16(10, 0);
  new Uint8Array(buffer, 12).set(image);
  return buffer;
}

describe("parseFrame", () => {
  it("reads the 12-byte header and keeps the image", async () => {
    const parsed = parseFrame(frame(FrameKind.preview_right, 14, 70_000, 2, [1, 2, 3]), "image/png");
    expect(parsed).toMatchObject({ kind: FrameKind.preview_right, index: 14, step: 70_000, sub: 2 });
    expect(parsed.image.type).toBe("image/png");
    const bytes = await new Promise<ArrayBuffer>((resolve) => {
      const reader = new FileReader();
      reader.onload = () => resolve(reader.result as ArrayBuffer);
      reader.readAsArrayBuffer(parsed.image);
    });
    expect([...new Uint8Array(bytes)]).toEqual([1, 2, 3]);
  });

  it("refuses short frames, other versions and unknown kinds", () => {
    expect(() => parseFrame(new ArrayBuffer(5))).toThrow(ProtocolError);
    const other = frame(0, 0, 0);
    new DataView(other).setUint8(0, 9);
    expect(() => parseFrame(other)).toThrow("protocol version 9");
    expect(() => parseFrame(frame(9, 0, 0))).toThrow("unknown frame kind 9");
  });
});

describe("messages", () => {
  it("accepts the server's message types and refuses anything else", () => {
    expect(parseServerMessage('{"type": "answer_ack", "query_id": "q3-0", "side": "left", "duplicate": false}').type).toBe(
      "answer_ack",
    );
    expect(() => parseServerMessage("not json")).toThrow(ProtocolError);
    expect(() => parseServerMessage('{"type": "teleport"}')).toThrow("unknown message type teleport");
    expect(() => parseServerMessage('{"type": "hello", "protocol_version": 1}')).toThrow("protocol version");
  });

  it("builds answers whose id is the query id and whose time never runs backwards", () => {
    expect(answerMessage("q5-1", "right", 1000, 990)).toEqual({
      type: "answer",
      query_id: "q5-1",
      side: "right",
      shown_at_ms: 1000,
      answered_at_ms: 1000,
      answer_id: "q5-1",
    });
  });

  it("puts the stream on the page's own server", () => {
    expect(streamUrl("https://study.example.org", "0123456789abcdef01234567")).toBe(
      "wss://study.example.org/api/v1/participant/episodes/0123456789abcdef01234567/stream",
    );
    expect(streamUrl("http://127.0.0.1:8000", "ab")).toBe("ws://127.0.0.1:8000/api/v1/participant/episodes/ab/stream");
  });

  it("maps close codes to what the view does", () => {
    expect(closeAction(1000, "episode_end")).toBe("done");
    expect(closeAction(1006, "")).toBe("reconnect");
    expect(closeAction(1011, "simulation_failed: reconnect to resume the drive")).toBe("reconnect");
    expect(closeAction(1013, "unavailable")).toBe("reconnect");
    expect(closeAction(4409, "episode_busy: the drive is open in another connection; retry in 3 s")).toBe("reconnect");
    expect(closeAction(4409, "episode_taken_over: the drive was opened in another window")).toBe("taken_over");
    expect(closeAction(4409, "episode_ended: this drive is over (completed)")).toBe("ended_elsewhere");
    expect(closeAction(4401, "unknown_token: unknown or replaced participant token")).toBe("session_lost");
    expect(closeAction(4404, "episode_not_found: no such episode")).toBe("fatal");
    expect(closeAction(4409, "model_changed: this drive was started with another driving model")).toBe("fatal");
    expect(closeAction(4408, "auth_timeout: send {'type': 'auth', 'token': ...} first")).toBe("fatal");
    expect(closeAction(1000, "constructor: not a reason of the table")).toBe("reconnect");
  });
});

class FakeSocket implements SocketLike {
  binaryType: BinaryType = "blob";
  readyState = 0;
  sent: Record<string, unknown>[] = [];
  closed: { code?: number; reason?: string } | null = null;
  onopen: ((event: Event) => void) | null = null;
  onmessage: ((event: MessageEvent) => void) | null = null;
  onclose: ((event: CloseEvent) => void) | null = null;
  onerror: ((event: Event) => void) | null = null;

  constructor(readonly url: string) {}

  send(data: string): void {
    this.sent.push(JSON.parse(data) as Record<string, unknown>);
  }

  close(code?: number, reason?: string): void {
    this.closed = { code, reason };
    this.readyState = 3;
  }

  open(): void {
    this.readyState = 1;
    this.onopen?.(new Event("open"));
  }

  text(message: Record<string, unknown>): void {
    this.onmessage?.(new MessageEvent("message", { data: JSON.stringify(message) }));
  }

  binary(data: ArrayBuffer): void {
    this.onmessage?.(new MessageEvent("message", { data }));
  }

  drop(code: number, reason = ""): void {
    this.readyState = 3;
    this.onclose?.({ code, reason } as CloseEvent);
  }

  types(): unknown[] {
    return this.sent.map((message) => message.type);
  }
}

function press(key: string): void {
  document.dispatchEvent(new KeyboardEvent("keydown", { key }));
}

function hello(overrides: Record<string, unknown> = {}): Record<string, unknown> {
  return {
    type: "hello",
    protocol_version: 2,
    episode_id: PAGE.episode_id,
    page_id: PAGE.id,
    block_label: "Car A",
    is_practice: false,
    duration_s: 20,
    countdown_s: 3,
    decision_interval_s: 1,
    frame: { mime_type: "image/png", width: 600, height: 150, rate_hz: 15, per_step: 15 },
    resumed: false,
    step: 0,
    t_s: 0,
    query_timeout_s: null,
    speed_m_s: 25,
    lane: 3,
    ...overrides,
  };
}

const QUERY = {
  type: "query",
  query_id: "q2-0",
  step: 2,
  t_s: 2,
  left: {
    side: "left",
    action: "lane_left",
    label: "Change to the left lane",
    preview_frames: 2,
    outcome: { lane: 2, speed_m_s: 25.0, crashed: false },
  },
  right: {
    side: "right",
    action: "slower",
    label: "Slow down",
    preview_frames: 2,
    outcome: { lane: 3, speed_m_s: 20.85, crashed: true },
  },
  timeout_s: null,
};

describe("liveDriveView", () => {
  let sockets: FakeSocket[];
  let clock: number;
  let notices: (string | null)[];
  let ended: number;
  let drawn: string[];

  beforeEach(() => {
    vi.useFakeTimers();
    drawn = [];
    // jsdom has no 2D context: record what is drawn on which canvas instead.
    vi.spyOn(HTMLCanvasElement.prototype, "getContext").mockImplementation(function (this: HTMLCanvasElement) {
      const name = this.className;
      return { drawImage: () => drawn.push(name) } as unknown as CanvasRenderingContext2D;
    } as unknown as HTMLCanvasElement["getContext"]);
    sockets = [];
    clock = 1_700_000_000_000;
    notices = [];
    ended = 0;
  });

  afterEach(() => {
    vi.useRealTimers();
    vi.restoreAllMocks();
    document.body.replaceChildren();
  });

  function mount(extra: Partial<LiveOptions> = {}) {
    const context: DriveContext = {
      page: PAGE,
      api: createApi({ baseUrl: BASE, token: () => "tok", fetch: () => Promise.reject(new Error("unused")) }),
      token: "tok",
      hooks: { ended: () => (ended += 1), notice: (message) => notices.push(message) },
    };
    const view = liveDriveView(context, {
      origin: "http://127.0.0.1:8000",
      socket: (url) => {
        const socket = new FakeSocket(url);
        sockets.push(socket);
        return socket;
      },
      now: () => clock,
      decode: async () => ({ width: 600, height: 150 }) as Picture,
      reconnectDelaysMs: [100, 400],
      ...extra,
    });
    document.body.append(view.element);
    return view;
  }

  const last = () => sockets.at(-1) as FakeSocket;
  const query = () => document.querySelector<HTMLElement>(".query");
  const option = (side: string) => document.querySelector<HTMLButtonElement>(`.option-${side}`);
  const flush = () => vi.advanceTimersByTimeAsync(0);

  async function askWithPreviews(socket: FakeSocket) {
    socket.text(QUERY);
    for (const kind of [FrameKind.preview_left, FrameKind.preview_right]) {
      for (const index of [0, 1]) socket.binary(frame(kind, index, 2));
    }
    await flush();
  }

  it("authenticates first, then starts only when the countdown is over", async () => {
    const view = mount();
    expect(last().url).toBe(`ws://127.0.0.1:8000/api/v1/participant/episodes/${PAGE.episode_id}/stream`);
    last().open();
    expect(last().sent).toEqual([{ type: "auth", token: "tok", protocol_version: 2 }]);
    expect(last().binaryType).toBe("arraybuffer");
    last().text(hello());
    expect(await view.resumable).toBe(false);
    expect(last().types()).toEqual(["auth"]);
    view.start();
    expect(last().types()).toEqual(["auth", "start"]);
    view.destroy();
    expect(last().closed).toEqual({ code: 1000, reason: "page_left" });
  });

  it("says a drive that already ran can resume without a countdown", async () => {
    const view = mount();
    last().open();
    last().text(hello({ resumed: true, step: 7, t_s: 7 }));
    expect(await view.resumable).toBe(true);
    expect(document.querySelector(".drive-time")?.textContent).toBe("Time left: 13 s");
    view.destroy();
  });

  it("shows the time left and the car's action as the stream plays (frames drawn on arrival)", async () => {
    const view = mount({ playout: "arrival" });
    last().open();
    last().text(hello());
    view.start();
    expect(document.querySelector(".drive-speed")?.textContent).toBe("Speed: 25 m/s (90 km/h)");
    last().text({ type: "action", step: 4, t_s: 4, action: "faster", label: "Speed up", speed_m_s: 27.6, lane: 1 });
    last().binary(frame(FrameKind.live, 0, 4));
    expect(document.querySelector(".drive-action")?.textContent).toBe("The car: Speed up");
    expect(document.querySelector(".drive-speed")?.textContent).toBe("Speed: 28 m/s (99 km/h)");
    expect(document.querySelector(".drive-time")?.textContent).toBe("Time left: 16 s");
    last().binary(frame(FrameKind.live, 14, 4));
    expect(document.querySelector(".drive-time")?.textContent).toBe("Time left: 15 s");
    await flush();
    expect(drawn).toEqual(["drive-canvas", "drive-canvas"]);
    view.destroy();
  });

  it("plays live frames on the steady 15 Hz clock from the buffer, and marks when each is drawn", async () => {
    window.interjectDriveTimings?.clear();
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    last().text({ type: "action", step: 4, t_s: 4, action: "faster", label: "Speed up", speed_m_s: 27.6, lane: 1 });
    for (const index of [0, 1, 2, 3]) last().binary(frame(FrameKind.live, index, 4)); // a burst of four
    await flush();
    expect(drawn).toEqual([]); // queued, not drawn on arrival
    expect(document.querySelector(".drive-time")?.textContent).toBe("Time left: 20 s");
    await vi.advanceTimersByTimeAsync(1000 / 15);
    expect(drawn).toEqual(["drive-canvas"]);
    expect(document.querySelector(".drive-time")?.textContent).toBe("Time left: 16 s");
    await vi.advanceTimersByTimeAsync(3 * (1000 / 15));
    expect(drawn).toHaveLength(4); // one per tick, not all at once
    await vi.advanceTimersByTimeAsync(1000);
    expect(drawn).toHaveLength(4); // ran dry: nothing more to draw
    const marks = window.interjectDriveTimings?.entries().filter((mark) => mark.kind === "frame") ?? [];
    expect(marks.map((mark) => [mark.step, mark.index, mark.playout])).toEqual([
      [4, 0, "buffer"],
      [4, 1, "buffer"],
      [4, 2, "buffer"],
      [4, 3, "buffer"],
    ]);
    const gaps = marks.slice(1).map((mark, k) => mark.t - (marks[k]?.t ?? 0));
    expect(gaps).toHaveLength(3);
    for (const gap of gaps) expect(Math.abs(gap - 1000 / 15)).toBeLessThan(1); // the timer's whole milliseconds
    view.destroy();
    await vi.advanceTimersByTimeAsync(1000);
    expect(drawn).toHaveLength(4);
  });

  it("plays out what was queued before a question, and drops what a lost connection left queued", async () => {
    window.interjectDriveTimings?.clear();
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    last().binary(frame(FrameKind.live, 14, 1)); // one frame: below the target of two
    await flush();
    last().text(QUERY); // the server waits for the answer: the run ends, so the lone frame plays
    await vi.advanceTimersByTimeAsync(1000 / 15);
    expect(drawn.filter((name) => name === "drive-canvas")).toHaveLength(1);
    last().text({ type: "query_timeout", query_id: "q2-0" });
    last().binary(frame(FrameKind.live, 0, 2)); // the next run's first frame, still filling up
    await flush();
    last().drop(1006, "");
    await vi.advanceTimersByTimeAsync(150); // the reconnection's wait: no tick plays the stale frame
    last().open();
    last().text(hello({ resumed: true, step: 2, t_s: 2 }));
    for (const index of [0, 1]) last().binary(frame(FrameKind.live, index, 3));
    await vi.advanceTimersByTimeAsync(1000);
    const marks = window.interjectDriveTimings?.entries().filter((mark) => mark.kind === "frame") ?? [];
    expect(marks.map((mark) => [mark.step, mark.index])).toEqual([
      [1, 14],
      [3, 0],
      [3, 1],
    ]);
    expect(new Set(marks.map((mark) => mark.run)).size).toBe(2);
    view.destroy();
  });

  it("draws on arrival when storage says so (the bench's before), else from the buffer", () => {
    expect(playoutMode()).toBe("buffer");
    window.localStorage.setItem(PLAYOUT_KEY, "arrival");
    expect(playoutMode()).toBe("arrival");
    window.localStorage.setItem(PLAYOUT_KEY, "something else");
    expect(playoutMode()).toBe("buffer");
    window.localStorage.removeItem(PLAYOUT_KEY);
  });

  it("marks a question's arrival, its previews becoming playable, the answer and its acknowledgement", async () => {
    window.interjectDriveTimings?.clear();
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    await askWithPreviews(last());
    press("ArrowRight");
    last().text({ type: "answer_ack", query_id: "q2-0", side: "right", duplicate: false });
    const marks = window.interjectDriveTimings?.entries() ?? [];
    expect(marks.map((mark) => [mark.kind, mark.queryId])).toEqual([
      ["query", "q2-0"],
      ["previews", "q2-0"],
      ["answer", "q2-0"],
      ["ack", "q2-0"],
    ]);
    view.destroy();
  });

  it("shows both options once their previews are in and answers with the arrow keys and the time taken", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    last().text(QUERY);
    expect(query()?.hidden).toBe(false);
    expect(option("left")?.textContent).toContain("Change to the left lane");
    expect(option("right")?.textContent).toContain("Slow down");
    expect(option("left")?.textContent).toContain("After 1 s: the second lane from the right, 25 m/s (90 km/h)");
    expect(option("right")?.textContent).toContain("After 1 s: the rightmost lane, 21 m/s (75 km/h), crashes");
    expect(option("right")?.getAttribute("aria-label")).toBe(
      "Right option: Slow down. After 1 s: the rightmost lane, 21 m/s (75 km/h), crashes",
    );
    expect(option("left")?.disabled).toBe(true);
    document.dispatchEvent(new KeyboardEvent("keydown", { key: "ArrowRight" }));
    expect(last().types()).toEqual(["auth", "start"]); // not before the options are shown
    for (const kind of [FrameKind.preview_left, FrameKind.preview_right]) {
      for (const index of [0, 1]) last().binary(frame(kind, index, 2));
    }
    await flush();
    expect(option("left")?.disabled).toBe(false);
    expect(drawn.filter((name) => name === "preview-canvas")).toHaveLength(2); // first frame of each clip
    await vi.advanceTimersByTimeAsync(70);
    expect(drawn.filter((name) => name === "preview-canvas")).toHaveLength(4); // the clips play
    clock += 2350;
    document.dispatchEvent(new KeyboardEvent("keydown", { key: "ArrowRight" }));
    expect(last().sent.at(-1)).toEqual({
      type: "answer",
      query_id: "q2-0",
      side: "right",
      shown_at_ms: 1_700_000_000_000,
      answered_at_ms: 1_700_000_002_350,
      answer_id: "q2-0",
    });
    expect(option("right")?.getAttribute("aria-pressed")).toBe("true");
    document.dispatchEvent(new KeyboardEvent("keydown", { key: "ArrowLeft" }));
    expect(last().sent.filter((message) => message.type === "answer")).toHaveLength(1);
    last().text({ type: "answer_ack", query_id: "q2-0", side: "right", duplicate: false });
    expect(query()?.hidden).toBe(true);
    view.destroy();
  });

  it("answers by click too", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    await askWithPreviews(last());
    option("left")?.click();
    expect(last().sent.at(-1)).toMatchObject({ type: "answer", side: "left", query_id: "q2-0" });
    view.destroy();
  });

  it("shows a lost connection, reconnects by itself, resumes and resends an unacknowledged answer", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    await askWithPreviews(last());
    clock += 1200;
    option("left")?.click();
    last().drop(1006);
    const overlay = document.querySelector<HTMLElement>(".drive-overlay");
    expect(overlay?.hidden).toBe(false);
    expect(overlay?.textContent).toContain("Connection lost");
    expect(sockets).toHaveLength(1);
    await vi.advanceTimersByTimeAsync(100);
    expect(sockets).toHaveLength(2);
    last().drop(1006); // still down: the next try waits longer
    await vi.advanceTimersByTimeAsync(100);
    expect(sockets).toHaveLength(2);
    await vi.advanceTimersByTimeAsync(300);
    expect(sockets).toHaveLength(3);
    last().open();
    last().text(hello({ resumed: true, step: 2, t_s: 2 }));
    expect(overlay?.hidden).toBe(true);
    expect(last().types()).toEqual(["auth", "event", "start"]);
    expect(last().sent[1]).toMatchObject({ kind: "reconnect", detail: { attempts: 2 } });
    clock += 5000;
    await askWithPreviews(last()); // the server asks the same question again
    expect(last().sent.at(-1)).toEqual({
      type: "answer",
      query_id: "q2-0",
      side: "left",
      shown_at_ms: 1_700_000_000_000,
      answered_at_ms: 1_700_000_001_200,
      answer_id: "q2-0",
    });
    view.destroy();
  });

  it("gives the socket up when the browser goes offline and reconnects when it is back", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    let online = true;
    vi.spyOn(navigator, "onLine", "get").mockImplementation(() => online);
    online = false;
    window.dispatchEvent(new Event("offline"));
    expect(sockets[0]?.closed).toEqual({ code: 1000, reason: "offline" });
    const overlay = document.querySelector<HTMLElement>(".drive-overlay");
    expect(overlay?.hidden).toBe(false);
    expect(overlay?.textContent).toContain("Connection lost");
    sockets[0]?.drop(1000, "offline"); // its own close event changes nothing
    await vi.advanceTimersByTimeAsync(1000);
    expect(sockets).toHaveLength(1); // no tries while offline
    online = true;
    window.dispatchEvent(new Event("online"));
    expect(sockets).toHaveLength(2);
    last().open();
    last().text(hello({ resumed: true, step: 3, t_s: 3 }));
    expect(overlay?.hidden).toBe(true);
    expect(last().types()).toEqual(["auth", "event", "start"]);
    view.destroy();
  });

  it("moves on when the drive ends, and does not reconnect after the server's normal close", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    for (const index of [12, 13, 14]) last().binary(frame(FrameKind.live, index, 19)); // the last second's end
    await flush();
    last().text({
      type: "episode_end",
      reason: "time_up",
      status: "completed",
      summary: { simulated_s: 20, questions: 3, answered: 3 },
      next_page_id: "block-1-survey",
    });
    expect(document.querySelector(".drive-state")?.textContent).toBe("The drive is over: 3 questions asked.");
    await flush();
    expect([drawn.length, ended]).toEqual([0, 0]); // the queued frames play first
    await vi.advanceTimersByTimeAsync(3 * (1000 / 15));
    expect(drawn).toHaveLength(3);
    await vi.advanceTimersByTimeAsync(1000 / 15);
    expect(ended).toBe(1); // then the page moves on
    last().drop(1000, "episode_end");
    await vi.advanceTimersByTimeAsync(5000);
    expect(sockets).toHaveLength(1);
    view.destroy();
  });

  it("stops and says so when another window took the drive over", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    last().drop(4409, "episode_taken_over: the drive was opened in another window");
    await vi.advanceTimersByTimeAsync(5000);
    expect(sockets).toHaveLength(1);
    expect(notices.at(-1)).toContain("another window");
    expect(document.querySelector(".drive-overlay")?.textContent).toBe("This drive continues in another window.");
    view.destroy();
  });

  it("closes the question when time runs out, and reports refused answers", async () => {
    const view = mount();
    last().open();
    last().text(hello());
    view.start();
    await askWithPreviews(last());
    last().text({ type: "query_timeout", query_id: "q2-0" });
    expect(query()?.hidden).toBe(true);
    expect(notices.at(-1)).toBe("No answer came in time, so the car decided by itself.");
    last().text({ type: "error", status: 409, error: "query_closed", detail: "this question timed out" });
    expect(notices.at(-1)).toBe("this question timed out");
    view.destroy();
  });
});
