// The one-time links form's fields, bound to a draft the dashboard keeps: its periodic redraw builds the form
// anew, and a half-filled form (a note typed, the pilot box ticked, the field left) must come back as it was.
import { h } from "../ui/dom";

/** What the researcher has entered in the links form so far. */
export interface LinkDraft {
  count: string;
  note: string;
  pilot: boolean;
}

/** The form as it first appears, and again after links were created. */
export function emptyLinkDraft(): LinkDraft {
  return { count: "1", note: "", pilot: false };
}

export interface LinkFields {
  count: HTMLInputElement;
  note: HTMLInputElement;
  pilot: HTMLInputElement;
}

/** The form's three inputs, filled from ``draft`` and writing every change back into it. */
export function linkFields(draft: LinkDraft): LinkFields {
  const count = h("input", { id: "link-count", name: "count", type: "number", min: 1, max: 500, required: true });
  const note = h("input", { id: "link-note", name: "note", maxlength: 200 });
  const pilot = h("input", { id: "link-pilot", name: "pilot", type: "checkbox" });
  count.value = draft.count;
  note.value = draft.note;
  pilot.checked = draft.pilot;
  count.addEventListener("input", () => (draft.count = count.value));
  note.addEventListener("input", () => (draft.note = note.value));
  pilot.addEventListener("change", () => (draft.pilot = pilot.checked));
  return { count, note, pilot };
}
