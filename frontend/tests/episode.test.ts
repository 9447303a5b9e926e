// The episode page (Start, countdown, then the drive view) and the status view mounted at the drive-view
// boundary while the live view is not in the build.
import { afterEach, describe, expect, it, vi } from "vitest";
import { createApi } from "../src/api/client";
import type { EpisodePage } from "../src/api/types";
import type { DriveContext, DriveMount } from "../src/drive/boundary";
import { episodeStatusView } from "../src/drive/status";
import { episodePage } from "../src/pages/episode";
import { BASE, PAGES, fakeServer, json } from "./fixtures";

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

describe("episodeStatusView", () => {
  it("follows the episode's status on the server and reports its end", async () => {
    vi.useFakeTimers();
    let status = "pending";
    const server = fakeServer(() =>
      json(200, { episode_id: PAGE.episode_id, page_id: PAGE.id, block_label: "Car A", is_practice: false, duration_s: 20, countdown_s: 3, status }),
    );
    let ended = 0;
    const context: DriveContext = {
      page: PAGE,
      api: createApi({ baseUrl: BASE, token: () => "t", fetch: server.fetch }),
      token: "t",
      hooks: { ended: () => (ended += 1), notice: () => undefined },
    };
    const view = episodeStatusView(context, 1000);
    expect(await view.resumable).toBe(false);
    view.start();
    expect(view.element.textContent).toContain("not included in this version");
    await vi.advanceTimersByTimeAsync(2500);
    expect(ended).toBe(0);
    status = "completed";
    await vi.advanceTimersByTimeAsync(1000);
    expect(ended).toBe(1);
    const polls = server.sent.length;
    await vi.advanceTimersByTimeAsync(5000);
    expect(server.sent.length).toBe(polls);
    expect(server.sent.every((sent) => sent.path === `/api/v1/participant/episodes/${PAGE.episode_id}`)).toBe(true);
  });

  it("reports a lost connection and keeps trying", async () => {
    vi.useFakeTimers();
    let online = false;
    const notices: (string | null)[] = [];
    const server = fakeServer(() =>
      online
        ? json(200, { episode_id: PAGE.episode_id, page_id: PAGE.id, block_label: "Car A", is_practice: false, duration_s: 20, countdown_s: 3, status: "running" })
        : Promise.reject(new TypeError("offline")),
    );
    const view = episodeStatusView(
      { page: PAGE, api: createApi({ baseUrl: BASE, token: () => "t", fetch: server.fetch }), token: "t", hooks: { ended: () => undefined, notice: (m) => notices.push(m) } },
      1000,
    );
    view.start();
    await vi.advanceTimersByTimeAsync(10);
    expect(notices.at(-1)).toContain("could not be reached");
    online = true;
    await vi.advanceTimersByTimeAsync(1000);
    expect(notices.at(-1)).toBeNull();
    view.destroy();
  });
});
