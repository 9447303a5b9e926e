// An episode page: what the drive is, a "Start" button, the countdown, then the drive view (mounted at the
// boundary in ../drive/boundary.ts). A drive that already ran on an earlier visit resumes without a countdown.
import type { EpisodePage } from "../api/types";
import type { DriveMount, DriveContext, DriveView } from "../drive/boundary";
import { type CountdownClock, countdown } from "../ui/countdown";
import { h, paragraphs } from "../ui/dom";

export interface EpisodePageView {
  element: HTMLElement;
  destroy(): void;
}

function describe(page: EpisodePage): string {
  const seconds = `${Math.round(page.duration_s)} seconds`;
  if (page.is_practice) return `A practice drive of ${seconds}.`;
  return `Drive ${page.episode_number} of ${page.episodes_in_block} with ${page.block_label ?? "this car"}: ${seconds}.`;
}

export function episodePage(
  page: EpisodePage,
  mount: DriveMount,
  context: Omit<DriveContext, "page">,
  clock?: CountdownClock,
): EpisodePageView {
  const drive: DriveView = mount({ ...context, page });
  const count = h("span", { class: "countdown-number" });
  const countdownBox = h(
    "div",
    { class: "countdown", role: "timer", "aria-live": "polite", "aria-atomic": "true", hidden: true },
    h("span", { class: "countdown-label" }, "The drive starts in "),
    count,
  );
  const startButton = h("button", { type: "button", class: "primary start-drive" }, "Start the drive");
  const intro = h(
    "div",
    { class: "episode-intro" },
    h("p", { class: "episode-facts" }, describe(page)),
    ...paragraphs(page.text),
    h("p", {}, "Press the button when you are ready. A short countdown comes first."),
    startButton,
  );
  let timer: { cancel(): void } | null = null;

  const begin = (): void => {
    intro.hidden = true;
    if (page.countdown_s <= 0) {
      drive.start();
      return;
    }
    countdownBox.hidden = false;
    timer = countdown(
      page.countdown_s,
      (remaining) => {
        count.textContent = String(remaining);
      },
      () => {
        countdownBox.hidden = true;
        timer = null;
        drive.start();
      },
      clock,
    );
  };
  startButton.addEventListener("click", begin);
  void drive.resumable.then((resume) => {
    if (resume && !intro.hidden) {
      intro.hidden = true;
      drive.start();
    }
  });

  const element = h("div", { class: "episode", "data-episode": page.episode_id }, intro, countdownBox, drive.element);
  return {
    element,
    destroy() {
      timer?.cancel();
      drive.destroy();
    },
  };
}
