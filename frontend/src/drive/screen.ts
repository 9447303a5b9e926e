// The drive's screen without the question: the status bar (time left, speed, the car's last action), the
// stream's canvas with its overlay, and the status line a screen reader announces. It draws live and still
// frames in the order they arrived and keeps the simulated clock that the time left is read from.
import { h } from "../ui/dom";
import { speedText } from "./labels";
import { type Picture, draw } from "./picture";
import { type Frame, FrameKind, type HelloMessage } from "./protocol";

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

  constructor(
    episodeId: string,
    durationS: number,
    private readonly decode: (image: Blob) => Promise<Picture>,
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
    this.rateHz = message.frame.rate_hz;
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

  /** A live or still frame: drawn after the ones before it; a still only if nothing newer came meanwhile. */
  frame(frame: Frame): void {
    const order = (this.latest += 1);
    const picture = this.decode(frame.image);
    this.drawing = this.drawing
      .then(() => picture)
      .then((decoded) => {
        if (order === this.latest || frame.kind === FrameKind.live) draw(this.canvas, decoded);
      })
      .catch(() => undefined);
    if (frame.kind === FrameKind.live) this.showTime(this.stepTime + (frame.index + 1) / this.rateHz);
  }

  private showSpeed(speedMS: number): void {
    this.speed.textContent = `Speed: ${speedText(speedMS)}`;
  }

  private showTime(t: number): void {
    const left = Math.max(0, Math.ceil(this.duration - t - 1e-6));
    this.timeLeft.textContent = `Time left: ${left} s`;
  }
}
