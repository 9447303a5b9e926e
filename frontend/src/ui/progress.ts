// The progress bar shown on every participant page: how far along the plan the participant is.
import { h } from "./dom";

export interface Progress {
  /** 0-based position of the current page. */
  index: number;
  /** Pages in the plan (the completion page included). */
  total: number;
}

/** The fraction done (0 on the first page, 1 on the last) and the words for it. */
export function progressText({ index, total }: Progress): { fraction: number; label: string } {
  const last = Math.max(total - 1, 1);
  const clamped = Math.min(Math.max(index, 0), last);
  return { fraction: clamped / last, label: `Step ${clamped + 1} of ${Math.max(total, 1)}` };
}

export function progressBar(progress: Progress): HTMLElement {
  const { fraction, label } = progressText(progress);
  const percent = Math.round(fraction * 100);
  const fill = h("div", { class: "progress-fill" });
  fill.style.width = `${percent}%`; // through the CSSOM: the server's Content-Security-Policy refuses style attributes
  return h(
    "div",
    { class: "progress" },
    h(
      "div",
      {
        class: "progress-track",
        role: "progressbar",
        "aria-label": "Progress through the study",
        "aria-valuemin": 0,
        "aria-valuemax": 100,
        "aria-valuenow": percent,
        "aria-valuetext": `${label} (${percent}% done)`,
      },
      fill,
    ),
    h("span", { class: "progress-label" }, label),
  );
}
