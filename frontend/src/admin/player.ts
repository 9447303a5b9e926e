// The replay player of the dashboard: a stored drive re-simulated by the server (the very frames the
// participant saw) played at 15 Hz on a canvas, with a scrubber and, under it, the queries on a timeline
// (both options, the answer and the response time); choosing a query shows the picture it was asked at.
import { type Api, ApiError, call } from "../api/client";
import { type Frame, FrameKind } from "../drive/protocol";
import { decodeImage, draw } from "../drive/picture";
import { h } from "../ui/dom";
import { type Timeline, answerText, frameTime, queryFrameIndex, responseTimeText, unpackFrames } from "./replay";

export class ReplayPlayer {
  readonly element: HTMLElement;
  private readonly canvas = h("canvas", { class: "replay-canvas", "aria-label": "The participant's view" });
  private readonly scrubber = h("input", { type: "range", min: 0, max: 0, value: 0, step: 1, "aria-label": "Frame" });
  private readonly clock = h("p", { class: "replay-clock", role: "status", "aria-live": "off" });
  private readonly play = h("button", { type: "button", class: "secondary", disabled: true }, "Play");
  private readonly body = h("div", { class: "replay-body" }, h("p", { role: "status" }, "Re-simulating the drive…"));
  private frames: Frame[] = [];
  private timeline: Timeline | null = null;
  private current = -1;
  private drawing = 0;
  private timer: number | null = null;

  constructor(
    private readonly api: Api,
    private readonly slug: string,
    readonly episodeId: string,
    onClose: () => void,
  ) {
    const close = h("button", { type: "button", class: "secondary" }, "Close replay");
    close.addEventListener("click", () => {
      this.stop();
      onClose();
    });
    this.play.addEventListener("click", () => (this.timer === null ? this.start() : this.stop()));
    this.scrubber.addEventListener("input", () => {
      this.stop();
      void this.show(Number(this.scrubber.value));
    });
    this.element = h(
      "section",
      { class: "panel replay", id: "replay", "aria-labelledby": "replay-heading", "data-episode": episodeId },
      h("div", { class: "admin-bar" }, h("h2", { id: "replay-heading" }, `Replay of drive ${episodeId}`), close),
      this.body,
    );
  }

  /** Fetch the timeline (database only) and the frames (a re-simulation), then show the first picture. */
  async load(): Promise<void> {
    const path = { params: { path: { slug: this.slug, episode_id: this.episodeId } } };
    try {
      const [timeline, body] = await Promise.all([
        call(this.api.GET("/api/v1/admin/studies/{slug}/episodes/{episode_id}/timeline", path)),
        call(this.api.GET("/api/v1/admin/studies/{slug}/episodes/{episode_id}/replay", { ...path, parseAs: "arrayBuffer" })),
      ]);
      this.timeline = timeline;
      this.frames = unpackFrames(body as ArrayBuffer);
    } catch (error) {
      const message = error instanceof ApiError ? error.detail : "The replay could not be loaded.";
      this.body.replaceChildren(h("div", { class: "alert", role: "alert" }, message));
      return;
    }
    this.scrubber.max = String(this.frames.length - 1);
    this.play.disabled = false;
    this.body.replaceChildren(
      h("p", {}, `${this.frames.length} frames (the first picture and ${this.frames.length - 1} live frames), status ${this.timeline.status}.`),
      this.canvas,
      h("div", { class: "inline replay-controls" }, this.play, this.scrubber, this.clock),
      this.queryTrack(),
      this.queryTable(),
    );
    await this.show(0);
  }

  private queryTrack(): HTMLElement {
    const track = h("div", { class: "replay-track", "aria-hidden": "true" });
    const last = Math.max(1, this.frames.length - 1);
    for (const query of this.timeline?.queries ?? []) {
      const at = queryFrameIndex(this.frames, query.step);
      const marker = h("span", { class: `replay-marker replay-${query.status}`, title: query.query_id });
      marker.style.left = `${(100 * at) / last}%`;
      track.append(marker);
    }
    return track;
  }

  private queryTable(): HTMLElement {
    const queries = this.timeline?.queries ?? [];
    if (queries.length === 0) return h("p", { class: "empty" }, "No question was asked in this drive.");
    const rows = queries.map((query) => {
      const seek = h("button", { type: "button", class: "secondary", "aria-label": `Show question ${query.query_id}` }, "Show");
      seek.addEventListener("click", () => {
        this.stop();
        void this.show(queryFrameIndex(this.frames, query.step));
      });
      const cells = [
        h("code", {}, query.query_id),
        `${query.t_s.toFixed(1)} s`,
        query.left.label,
        query.right.label,
        answerText(query),
        responseTimeText(query),
        seek,
      ];
      return h("tr", { "data-query": query.query_id }, ...cells.map((cell) => h("td", {}, cell)));
    });
    const headers = ["Question", "Asked at", "Left option", "Right option", "Answer", "Response time", ""];
    return h(
      "div",
      { class: "table-wrap" },
      h(
        "table",
        { class: "replay-queries" },
        h("caption", {}, "Questions of this drive"),
        h("thead", {}, h("tr", {}, ...headers.map((header) => h("th", { scope: "col" }, header)))),
        h("tbody", {}, ...rows),
      ),
    );
  }

  /** Draw frame ``index`` (decoded now; a later call wins over one still decoding). */
  private async show(index: number): Promise<void> {
    const frame = this.frames[index];
    if (!frame) return;
    const ticket = ++this.drawing;
    const picture = await decodeImage(frame.image);
    if (ticket !== this.drawing) return;
    draw(this.canvas, picture);
    this.current = index;
    this.scrubber.value = String(index);
    this.canvas.dataset.frame = String(index);
    const kind = frame.kind === FrameKind.still ? "first picture" : `step ${frame.step}, frame ${frame.index + 1} of 15`;
    const rate = this.timeline?.frame_rate_hz ?? 15;
    const asked = this.timeline?.queries.filter((query) => queryFrameIndex(this.frames, query.step) === index) ?? [];
    const question = asked.length > 0 ? ` — question ${asked.map((query) => query.query_id).join(", ")} on screen` : "";
    this.clock.textContent = `t = ${frameTime(frame, rate).toFixed(2)} s (${kind})${question}`;
  }

  private start(): void {
    let next = this.current >= this.frames.length - 1 ? 0 : this.current + 1;
    this.play.textContent = "Pause";
    const rate = this.timeline?.frame_rate_hz ?? 15;
    const tick = () => {
      if (next >= this.frames.length) {
        this.stop();
        return;
      }
      void this.show(next);
      next += 1;
      this.timer = window.setTimeout(tick, 1000 / rate);
    };
    tick();
  }

  stop(): void {
    if (this.timer !== null) window.clearTimeout(this.timer);
    this.timer = null;
    this.play.textContent = "Play";
  }
}
