// The pages without forms: consent, instructions, the debrief (completion code or redirect), declined.
import type { Completion, ConsentPage, InstructionsPage } from "../api/types";
import { h, paragraphs } from "../ui/dom";
import { queryPicture } from "./query-picture";

function busy(button: HTMLButtonElement, run: () => Promise<void>): void {
  const label = button.textContent;
  button.disabled = true;
  button.setAttribute("aria-busy", "true");
  void run().finally(() => {
    button.disabled = false;
    button.removeAttribute("aria-busy");
    button.textContent = label;
  });
}

export function consentPage(page: ConsentPage, answer: (agree: boolean) => Promise<void>): HTMLElement {
  const agree = h("button", { type: "button", class: "primary" }, page.agree_label);
  const decline = h("button", { type: "button", class: "secondary" }, page.decline_label);
  agree.addEventListener("click", () => busy(agree, () => answer(true)));
  decline.addEventListener("click", () => busy(decline, () => answer(false)));
  return h("div", { class: "consent" }, h("div", { class: "prose" }, ...paragraphs(page.text)), h("div", { class: "actions" }, agree, decline));
}

export function instructionsPage(
  page: InstructionsPage,
  withPicture: boolean,
  next: () => Promise<void>,
): HTMLElement {
  const button = h("button", { type: "button", class: "primary" }, "Continue");
  button.addEventListener("click", () => busy(button, next));
  return h(
    "div",
    { class: "instructions" },
    h("div", { class: "prose" }, ...paragraphs(page.text)),
    withPicture ? queryPicture() : null,
    h("div", { class: "actions" }, button),
  );
}

/** The debrief: the message, then the completion code (with a copy button) and/or the way back. */
export function completePage(completion: Completion, redirect: (url: string) => void): HTMLElement {
  const parts: HTMLElement[] = [h("div", { class: "prose" }, ...paragraphs(completion.message))];
  if (completion.code) {
    const copy = h("button", { type: "button", class: "secondary" }, "Copy code");
    const copied = h("span", { class: "copied", role: "status" });
    copy.addEventListener("click", () => {
      const code = completion.code ?? "";
      void navigator.clipboard?.writeText(code).then(
        () => (copied.textContent = "Copied."),
        () => (copied.textContent = "Copying is not allowed here; please select the code and copy it."),
      );
    });
    parts.push(
      h(
        "div",
        { class: "completion-code" },
        h("p", {}, "Your completion code:"),
        h("p", { class: "code", "data-testid": "completion-code" }, completion.code),
        h("div", { class: "actions" }, copy, copied),
      ),
    );
  }
  if (completion.redirect_url) {
    const url = completion.redirect_url;
    parts.push(
      h(
        "p",
        {},
        h("a", { class: "button primary", href: url, rel: "noreferrer" }, "Return to the study platform"),
      ),
    );
    if (!completion.code) {
      parts.push(h("p", { role: "status" }, "You will be taken back automatically in a few seconds."));
      redirect(url);
    }
  }
  return h("div", { class: "complete" }, ...parts);
}

export function declinedPage(message: string): HTMLElement {
  return h("div", { class: "declined prose" }, ...paragraphs(message));
}
