// The question panel: both options with their labels, outcomes and preview clips side by side, shown once
// every preview frame is in, answered by click or the left/right arrow keys. The time to answer counts from
// when the options were shown, also across a reconnection that asks the same question again.
import { isTouchOnly } from "../ui/device";
import { h } from "../ui/dom";
import { outcomeText } from "./labels";
import { type Picture, draw } from "./picture";
import { type AnswerMessage, type Frame, FrameKind, type QueryMessage, type Side, answerMessage } from "./protocol";

const SIDES = ["left", "right"] as const;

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

export interface QueryPanelOptions {
  /** Wall clock for response times [ms since the epoch]. */
  now: () => number;
  decode: (image: Blob) => Promise<Picture>;
  /** Milliseconds per preview frame. */
  previewMs: number;
  /** Sends the answer if the socket is open (else it goes again when the question is asked again). */
  send: (answer: AnswerMessage) => boolean;
  /** What the drive's status line says. */
  setState: (text: string) => void;
  /** The question opens or closes (the page marks itself). */
  setAsking: (asking: boolean) => void;
  /** Notes when a question's previews become playable and when its answer leaves (./timings.ts). */
  mark?: (kind: "previews" | "answer", queryId: string) => void;
}

function optionView(side: Side): OptionView {
  const canvas = h("canvas", { class: "preview-canvas", width: 600, height: 150, "aria-hidden": "true" });
  const label = h("span", { class: "option-label" });
  const outcome = h("span", { class: "option-outcome" });
  const key = side === "left" ? "←" : "→";
  const button = h(
    "button",
    { type: "button", class: `option option-${side}`, "data-side": side, disabled: true },
    canvas,
    label,
    outcome,
    h("span", { class: "option-key" }, h("kbd", {}, key), side === "left" ? " left arrow" : " right arrow"),
  );
  return { button, canvas, label, outcome };
}

export class QueryPanel {
  readonly element: HTMLElement;
  private readonly sides: Record<Side, OptionView> = { left: optionView("left"), right: optionView("right") };
  private readonly note: HTMLElement;
  private query: OpenQuery | null = null;
  private readonly shownAt = new Map<string, number>();
  private previewTimer: number | null = null;
  private readonly onKey = (event: KeyboardEvent): void => {
    if (this.query === null || event.altKey || event.ctrlKey || event.metaKey) return;
    if (event.key === "ArrowLeft" || event.key === "ArrowRight") {
      event.preventDefault();
      this.pick(event.key === "ArrowLeft" ? "left" : "right");
    }
  };

  constructor(
    episodeId: string,
    private readonly options: QueryPanelOptions,
  ) {
    const title = h("h2", { id: `query-title-${episodeId}` }, "Which do you prefer?");
    this.note = h("p", { class: "query-note", "aria-live": "polite" });
    this.element = h(
      "section",
      { class: "query", hidden: true, "aria-labelledby": title.id },
      title,
      this.note,
      h("div", { class: "query-options" }, this.sides.left.button, this.sides.right.button),
    );
    for (const side of SIDES) this.sides[side].button.addEventListener("click", () => this.pick(side));
    document.addEventListener("keydown", this.onKey);
  }

  /** Whether the question ``queryId`` is the open one (any open one without an id). */
  isOpen(queryId?: string): boolean {
    return this.query !== null && (queryId === undefined || this.query.message.query_id === queryId);
  }

  /** Whether the open question has been answered here (sent or waiting for the socket). */
  isAnswered(): boolean {
    return this.query !== null && this.query.answer !== null;
  }

  open(message: QueryMessage): void {
    const previous = this.query;
    this.query = {
      message,
      previews: { left: [], right: [] },
      expected: { left: message.left.preview_frames, right: message.right.preview_frames },
      shownAt: null,
      // The same question again after a reconnection: the answer already given is sent again (a no-op if stored).
      answer: previous?.message.query_id === message.query_id ? previous.answer : null,
    };
    for (const side of SIDES) {
      const view = this.sides[side];
      view.label.textContent = message[side].label;
      view.outcome.textContent = outcomeText(message[side].outcome);
      const name = `${side === "left" ? "Left" : "Right"} option: ${message[side].label}`;
      view.button.setAttribute("aria-label", `${name}. ${view.outcome.textContent}`);
      view.button.removeAttribute("aria-pressed");
      view.button.disabled = true;
    }
    this.note.textContent = "Loading the two options…";
    this.element.hidden = false;
    this.options.setAsking(true);
    this.element.scrollIntoView?.({ block: "nearest" });
    this.options.setState("The car is asking you a question.");
    this.maybeShow(this.query);
  }

  close(): void {
    this.stopPreviews();
    this.query = null;
    this.element.hidden = true;
    this.options.setAsking(false);
    this.options.setState("Driving.");
  }

  /** A preview frame of the open question's options (frames of another step are stale and dropped). */
  preview(frame: Frame): void {
    const side: Side = frame.kind === FrameKind.preview_left ? "left" : "right";
    const current = this.query;
    if (current === null || frame.step !== current.message.step) return;
    void this.options.decode(frame.image).then((picture) => {
      if (this.query !== current) return;
      current.previews[side][frame.index] = picture;
      this.maybeShow(current);
    });
  }

  destroy(): void {
    this.stopPreviews();
    document.removeEventListener("keydown", this.onKey);
  }

  private pick(side: Side): void {
    const current = this.query;
    if (current === null || current.shownAt === null || current.answer !== null) return;
    current.answer = answerMessage(current.message.query_id, side, current.shownAt, this.options.now());
    this.sides[side].button.setAttribute("aria-pressed", "true");
    for (const other of SIDES) this.sides[other].button.disabled = true;
    this.note.textContent = `You chose: ${current.message[side].label}. Sending…`;
    this.options.mark?.("answer", current.message.query_id);
    this.options.send(current.answer);
  }

  private maybeShow(current: OpenQuery): void {
    if (current.shownAt !== null) return;
    for (const side of SIDES) {
      const frames = current.previews[side];
      for (let index = 0; index < current.expected[side]; index += 1) if (!frames[index]) return;
    }
    const id = current.message.query_id;
    this.options.mark?.("previews", id);
    current.shownAt = this.shownAt.get(id) ?? this.options.now();
    this.shownAt.set(id, current.shownAt);
    for (const side of SIDES) this.sides[side].button.disabled = false;
    this.note.textContent = isTouchOnly()
      ? "Tap the option you prefer."
      : "Click the option you prefer, or press the left or right arrow key.";
    this.options.setState("The car is asking you a question. The drive continues after your answer.");
    this.playPreviews(current);
    if (current.answer !== null) this.options.send(current.answer);
  }

  private playPreviews(current: OpenQuery): void {
    this.stopPreviews();
    let tick = 0;
    const longest = Math.max(current.expected.left, current.expected.right, 1);
    const hold = Math.round(500 / this.options.previewMs); // rest on the last frame before the clip starts again
    const show = (): void => {
      const index = Math.min(tick % (longest + hold), longest - 1);
      for (const side of SIDES) {
        const frames = current.previews[side];
        const picture = frames[Math.min(index, frames.length - 1)];
        if (picture) draw(this.sides[side].canvas, picture);
      }
      tick += 1;
    };
    show();
    this.previewTimer = window.setInterval(show, this.options.previewMs);
  }

  private stopPreviews(): void {
    if (this.previewTimer !== null) window.clearInterval(this.previewTimer);
    this.previewTimer = null;
  }
}
