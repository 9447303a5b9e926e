// The connection and device check page (it measures on its own and reports; the server decides), and the
// page a participant who failed it sees: why, and on Prolific the way back to the platform.
import type { ScreenedOut, ScreeningPage } from "../api/types";
import { h, paragraphs } from "../ui/dom";

const REASONS: Record<ScreenedOut["failed"][number], string> = {
  round_trip: "Your connection takes too long to answer.",
  throughput: "Your connection is too slow to show the drives smoothly.",
  viewport: "Your browser window is too small to show the drives.",
  touch_only: "This study needs a mouse or trackpad; it cannot be done on a touch screen only.",
};

/**
 * The check: the protocol's text and a status line while ``run`` measures and reports. It starts by itself;
 * when ``run`` settles with the page still shown (the server's answer replaces it otherwise), the check did
 * not finish and can be started again.
 */
export function screeningPage(page: ScreeningPage, run: () => Promise<void>): HTMLElement {
  const status = h("p", { class: "screening-status", role: "status", "aria-live": "polite" }, "Measuring…");
  const again = h("button", { type: "button", class: "secondary", hidden: true }, "Check again");
  const start = (): void => {
    again.hidden = true;
    status.textContent = "Measuring…";
    void run().finally(() => {
      status.textContent = "The check did not finish.";
      again.hidden = false;
    });
  };
  again.addEventListener("click", start);
  queueMicrotask(start);
  return h("div", { class: "screening" }, h("div", { class: "prose" }, ...paragraphs(page.text)), status, again);
}

/** The end for a participant screened out: the protocol's message, the reasons, and the way back. */
export function screenedOutPage(screenedOut: ScreenedOut): HTMLElement {
  const parts: HTMLElement[] = [h("div", { class: "prose" }, ...paragraphs(screenedOut.message))];
  if (screenedOut.failed.length > 0) {
    parts.push(h("ul", { class: "screening-reasons" }, ...screenedOut.failed.map((name) => h("li", {}, REASONS[name]))));
  }
  if (screenedOut.prolific) {
    if (screenedOut.return_url) {
      parts.push(
        h("p", {}, h("a", { class: "button primary", href: screenedOut.return_url, rel: "noreferrer" }, "Return to Prolific")),
      );
    } else {
      parts.push(
        h(
          "p",
          { class: "prolific-return" },
          "Please return this study on Prolific (“Return submission”), so that your place goes to someone else.",
        ),
      );
    }
  }
  return h("div", { class: "screened-out" }, ...parts);
}
