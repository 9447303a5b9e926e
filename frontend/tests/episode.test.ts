// The episode page: Start, the countdown, then the drive view mounted at the boundary.
import { afterEach, describe, expect, it, vi } from "vitest";
import { createApi } from "../src/api/client";
import type { EpisodePage } from "../src/api/types";
import type { DriveMount } from "../src/drive/boundary";
import { episodePage } from "../src/pages/episode";
import { BASE, PAGES } from "./fixtures";

const PAGE = PAGES[3] as EpisodePage;

afterEach(() => {
  vi.useRealTimers();
  document.body.replaceChildren();
});

function fakeDrive(resumable: boolean) {
  const calls: string[] = [];
  const mount: DriveMount = () => ({
    element: Object.assign(document.createElement("div"), { className: "fake-drive" }),
    resumable: Promise.resolve(resumable),
    start: () => calls.push("start"),
    destroy: () => calls.push("destroy"),
  });
  return { mount, calls };
}

const hooks = { ended: () => undefined, notice: () => undefined };
const api = createApi({ baseUrl: BASE, token: () => "t", fetch: () => Promise.reject(new Error("unused")) });

describe("episodePage", () => {
  it("counts down from the page's countdown after Start, then starts the drive", async () => {
    vi.useFakeTimers();
    const drive = fakeDrive(false);
    const view = episodePage(PAGE, drive.mount, { api, token: "t", hooks });
    document.body.append(view.element);
    await vi.advanceTimersByTimeAsync(0);
    const number = () => view.element.querySelector(".countdown-number")?.textContent;
    expect(view.element.querySelector<HTMLElement>(".countdown")?.hidden).toBe(true);
    view.element.querySelector<HTMLButtonElement>(".start-drive")?.click();
    expect(view.element.querySelector<HTMLElement>(".countdown")?.hidden).toBe(false);
    expect(view.element.querySelector(".countdown")?.getAttribute("role")).toBe("timer");
    expect(number()).toBe("3");
    await vi.advanceTimersByTimeAsync(1100);
    expect(number()).toBe("2");
    expect(drive.calls).toEqual([]);
    await vi.advanceTimersByTimeAsync(2000);
    expect(drive.calls).toEqual(["start"]);
    view.destroy();
    expect(drive.calls).toEqual(["start", "destroy"]);
  });

  it("resumes a drive that already ran without a countdown", async () => {
    const drive = fakeDrive(true);
    const view = episodePage(PAGE, drive.mount, { api, token: "t", hooks });
    await Promise.resolve();
    await Promise.resolve();
    expect(drive.calls).toEqual(["start"]);
    expect(view.element.querySelector<HTMLElement>(".episode-intro")?.hidden).toBe(true);
  });
});
