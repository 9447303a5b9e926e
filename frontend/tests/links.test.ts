// The links form survives the dashboard's redraw: fields built again from the same draft hold what was entered.
import { describe, expect, it } from "vitest";
import { emptyLinkDraft, linkFields } from "../src/admin/links";

function type(input: HTMLInputElement, value: string): void {
  input.value = value;
  input.dispatchEvent(new Event("input"));
}

describe("linkFields", () => {
  it("starts at one link, no note, not pilot", () => {
    const { count, note, pilot } = linkFields(emptyLinkDraft());
    expect([count.value, note.value, pilot.checked]).toEqual(["1", "", false]);
  });

  it("gives a rebuilt form what was entered in the one it replaces", () => {
    const draft = emptyLinkDraft();
    const first = linkFields(draft);
    document.body.append(first.count, first.note, first.pilot); // on the page, as the dashboard's are
    type(first.count, "12");
    type(first.note, "second wave, Prolific batch 3");
    first.pilot.click(); // ticks it and fires change
    document.body.replaceChildren(); // the redraw
    const redrawn = linkFields(draft);
    expect([redrawn.count.value, redrawn.note.value, redrawn.pilot.checked]).toEqual(["12", "second wave, Prolific batch 3", true]);
    expect(draft).toEqual({ count: "12", note: "second wave, Prolific batch 3", pilot: true });
  });

  it("keeps each draft to its own form", () => {
    const draft = emptyLinkDraft();
    type(linkFields(draft).note, "typed");
    expect(linkFields(emptyLinkDraft()).note.value).toBe("");
  });
});
