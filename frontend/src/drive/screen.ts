// The drive's screen without the question: the status bar (time left, speed, the car's last action), the
// stream's canvas with its overlay, and the status line a screen reader announces. It keeps the simulated
// clock that the time left is read from, and shows live frames one of two ways (the playout mode):
// "buffer" (the default) queues them in a small adaptive buffer (./playout.ts) and draws one per tick of a
// steady clock at the stream's rate, so jitter and short stalls do not reach the screen; "arrival" draws each
// as soon as it is decoded (the network bench measures both). Stills are drawn at once. Every live frame
// drawn is marked in the page's timing ring (./timings.ts).
import { h } from "../ui/dom";
import { speedText } from "./labels";
import { type Picture, draw } from "./picture";
import { PlayoutBuffer } from "./playout";
import { type Frame, FrameKind, type HelloMessage } from "./protocol";
import { type TimingRing, driveTimings, timingNow } from "./timings";

export type PlayoutMode = "buffer" | "arrival";

/** A decoded live frame waiting for its tick. */
interface Queued {
  picture: Picture;
  step: number;
  index: number;
  run: number;
  /** The simulated time once it is shown [s]. */
  tS: number;
}

/** The longest a drive's end waits for its queued frames to play [ms]: more than the deepest buffer holds. */
export const PLAY_OUT_LIMIT_MS = 1500;

export class DriveScreen {
  readonly element: HTMLElement;
  private readonly canvas: HTMLCanvasElement;
  private readonly overlay: HTMLElement;
  private readonly timeLeft: HTMLElement;
  private readonly speed: HTMLElement;
  private readonly lastAction: HTMLElement;
  private readonly status: HTMLElement;
  private duration: number;
  private stepTime = 0;
  private rateHz = 15;
  private drawing: Promise<void> = Promise.resolve();
  private latest = 0;
  private run = 0;
  private readonly buffer = new PlayoutBuffer<Queued>();
  private clock: number | null = null;

  constructor(
    episodeId: string,
    durationS: number,
    private readonly decode: (image: Blob) => Promise<Picture>,
    readonly playout: PlayoutMode = "buffer",
    private readonly timings: TimingRing = driveTimings(),
  ) {
    this.duration = durationS;
    this.canvas = h("canvas", {
      class: "drive-canvas",
      width: 600,
      height: 150,
      role: "img",
      "aria-label": "Live view of the drive from above: your car is the green one",
    });
    this.overlay = h("div", { class: "drive-overlay", hidden: true });
    this.timeLeft = h("span", { class: "drive-time" });
    this.speed = h("span", { class: "drive-speed" });
    this.lastAction = h("span", { class: "drive-action" });
    this.status = h("p", { class: "drive-state", role: "status", "aria-live": "polite" }, "Connecting to the car…");
    this.element = h(
      "div",
      { class: "drive-host", "data-episode": episodeId },
      h("div", { class: "drive-bar" }, this.timeLeft, this.speed, this.lastAction),
      h("div", { class: "drive-stage" }, this.canvas, this.overlay),
      this.status,
    );
    this.showTime(0);
  }

  /** Places ``part`` (the question panel) below the status line. */
  append(part: HTMLElement): void {
    this.element.append(part);
  }

  setState(text: string): void {
    this.status.textContent = text;
  }

  showOverlay(text: string | null): void {
    this.overlay.hidden = text === null;
    this.overlay.textContent = text ?? "";
  }

  setAsking(asking: boolean): void {
    this.element.classList.toggle("asking", asking);
  }

  /** Where the (re)connected stream stands: frame size and rate, the episode's length, its clock, the speed. */
  hello(message: HelloMessage): void {
    this.duration = message.duration_s;
    this.stepTime = message.t_s;
    this.run += 1; // a new connection resumes where the server left off: what is queued is stale
    this.inOrder(() => this.buffer.clear());
    if (this.rateHz !== message.frame.rate_hz) this.stopClock();
    this.rateHz = message.frame.rate_hz;
    if (this.playout === "buffer") this.startClock();
    this.canvas.width = message.frame.width;
    this.canvas.height = message.frame.height;
    this.showTime(message.t_s);
    this.showSpeed(message.speed_m_s);
    this.showOverlay(null);
  }

  /** The car acted at simulated time ``tS``; the step's frames count from there. */
  action(label: string, tS: number, speedMS: number): void {
    this.stepTime = tS;
    this.lastAction.textContent = `The car: ${label}`;
    this.showSpeed(speedMS);
  }

  /** The server paused the stream (a question) or ended it: what is queued plays out, then the next run
   * fills the buffer again before it plays. */
  endRun(): void {
    this.run += 1;
    this.inOrder(() => this.buffer.endRun());
  }

  /** A live or still frame, decoded in arrival order: a live one drawn when its turn comes (on the playout
   * clock, or at once on arrival), a still at once if nothing newer came meanwhile. */
  frame(frame: Frame): void {
    const order = (this.latest += 1);
    const picture = this.decode(frame.image);
    const live = frame.kind === FrameKind.live;
    const queued = { step: frame.step, index: frame.index, run: this.run, tS: this.liveTime(frame) };
    this.drawing = this.drawing
      .then(() => picture)
      .then((decoded) => {
        if (!live) {
          if (order === this.latest) draw(this.canvas, decoded);
        } else if (this.playout === "buffer") {
          this.buffer.push({ ...queued, picture: decoded });
        } else this.show({ ...queued, picture: decoded });
      })
      .catch(() => undefined);
    if (live && this.playout === "arrival") this.showTime(queued.tS);
  }

  /** Resolves once every live frame that arrived so far has been drawn, or after ``limitMs`` (a background
   * tab's clock may not tick): the end of a drive waits for it, so the buffer's last frames are seen. */
  played(limitMs = PLAY_OUT_LIMIT_MS): Promise<void> {
    const tickMs = 1000 / this.rateHz;
    return this.drawing.then(
      () =>
        new Promise<void>((resolve) => {
          let waited = 0;
          const check = (): void => {
            if (this.buffer.depth === 0 || waited >= limitMs) return resolve();
            waited += tickMs;
            window.setTimeout(check, tickMs);
          };
          check();
        }),
    );
  }

  /** Stops the playout clock (the page goes). */
  destroy(): void {
    this.stopClock();
    this.buffer.clear();
  }

  /** Runs ``step`` after the frames that arrived before it are decoded and placed. */
  private inOrder(step: () => void): void {
    this.drawing = this.drawing.then(step).catch(() => undefined);
  }

  private liveTime(frame: Frame): number {
    return this.stepTime + (frame.index + 1) / this.rateHz;
  }

  private show(item: Queued): void {
    draw(this.canvas, item.picture);
    this.timings.mark({
      kind: "frame",
      t: timingNow(),
      run: item.run,
      step: item.step,
      index: item.index,
      playout: this.playout,
    });
  }

  private startClock(): void {
    if (this.clock !== null) return;
    this.clock = window.setInterval(() => {
      const item = this.buffer.tick();
      if (item === null) return;
      this.show(item);
      this.showTime(item.tS);
    }, 1000 / this.rateHz);
  }

  private stopClock(): void {
    if (this.clock !== null) window.clearInterval(this.clock);
    this.clock = null;
  }

  private showSpeed(speedMS: number): void {
    this.speed.textContent = `Speed: ${speedText(speedMS)}`;
  }

  private showTime(t: number): void {
    const left = Math.max(0, Math.ceil(this.duration - t - 1e-6));
    this.timeLeft.textContent = `Time left: ${left} s`;
  }
}
