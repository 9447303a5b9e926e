// The connection check: its arithmetic, what it asks the server and reports, and the pages it leads to
// (the next page when the server lets the participant on; the screened-out page, with the way back to
// Prolific, when it does not).
import { afterEach, beforeEach, describe, expect, it } from "vitest";
import { createApi } from "../src/api/client";
import type { Page, ParticipantState, ScreeningPage } from "../src/api/types";
import { ParticipantFlow } from "../src/participant/flow";
import { PINGS, measure, median, throughputMbitS } from "../src/participant/screening";
import { saveEntry } from "../src/storage";
import { BASE, type Handler, PAGES, fakeServer, json, stateAt } from "./fixtures";

const DOWNLOAD_BYTES = 262_144;
const SCREENING: ScreeningPage = {
  kind: "screening",
  id: "screening",
  title: "Checking your connection",
  text: "A few seconds.",
  min_throughput_mbit_s: 1,
  max_round_trip_ms: 200,
  min_viewport_width_px: 360,
  min_viewport_height_px: 480,
  allow_touch_only: true,
  download_bytes: DOWNLOAD_BYTES,
};
const WITH_CHECK: Page[] = [PAGES[0] as Page, SCREENING, ...PAGES.slice(1)];
const at = (index: number, overrides: Partial<ParticipantState> = {}): ParticipantState => ({
  ...stateAt(0),
  pages: WITH_CHECK,
  page_index: index,
  current_page_id: WITH_CHECK[index]?.id ?? "",
  ...overrides,
});
const download = () =>
  new Response(new Uint8Array(DOWNLOAD_BYTES), { status: 200, headers: { "Content-Type": "application/octet-stream" } });
const settle = async () => {
  for (let i = 0; i < 20; i += 1) await new Promise((resolve) => setTimeout(resolve, 0));
};

beforeEach(() => sessionStorage.clear());
afterEach(() => document.body.replaceChildren());

describe("the arithmetic", () => {
  it("takes the median round trip, robust to one slow first request", () => {
    expect(median([400, 30, 32, 31, 29])).toBe(31);
    expect(median([10, 20])).toBe(15);
  });

  it("computes throughput over the transfer, one round trip taken off", () => {
    expect(throughputMbitS(DOWNLOAD_BYTES, 2100 + 40, 40)).toBeCloseTo(0.9986, 4);
    expect(throughputMbitS(1000, 0, 50)).toBe(8); // a download within a tick counts as taking 1 ms
  });
});

describe("measure", () => {
  it("pings, downloads and reports the figures with the device's viewport and pointer", async () => {
    let t = 0;
    const server = fakeServer(({ path }) => {
      if (path.endsWith("/ping")) {
        t += 40;
        return json(200, { pong: true });
      }
      t += 2140;
      return download();
    });
    const api = createApi({ baseUrl: BASE, token: () => "tok", fetch: server.fetch });
    const report = await measure(api, { width: 390, height: 664, touchOnly: true }, { now: () => t });
    expect(server.sent.map((s) => s.path)).toEqual([
      ...Array(PINGS).fill("/api/v1/participant/screening/ping"),
      "/api/v1/participant/screening/download",
    ]);
    expect(server.sent.every((s) => s.authorization === "Bearer tok")).toBe(true);
    expect(report).toEqual({
      round_trip_ms: 40,
      throughput_mbit_s: 0.999,
      viewport_width_px: 390,
      viewport_height_px: 664,
      touch_only: true,
    });
  });
});

describe("the check in the flow", () => {
  function setup(handler: Handler) {
    const server = fakeServer(handler);
    const root = document.createElement("main");
    document.body.replaceChildren(root);
    saveEntry("demo", { token: "tok-1", entryKey: "anonymous" });
    let flow: ParticipantFlow;
    const api = createApi({ baseUrl: BASE, token: () => flow.token, fetch: server.fetch });
    flow = new ParticipantFlow(root, "demo", { api, device: () => ({ width: 1280, height: 720, touchOnly: false }) });
    return { flow, root, sent: server.sent };
  }

  const checking = (after: ParticipantState) => ({ path, method }: { path: string; method: string }) => {
    if (path === "/api/v1/participant/state") return json(200, at(1));
    if (path.endsWith("/ping")) return json(200, { pong: true });
    if (path.endsWith("/download")) return download();
    if (method === "POST" && path === "/api/v1/participant/screening") return json(200, after);
    return json(200, { stored: 0, duplicates: 0 });
  };

  it("measures by itself, reports, and shows the next page when the server lets the participant on", async () => {
    const { flow, root, sent } = setup(checking(at(2)));
    await flow.begin("");
    expect(root.querySelector("h1")?.textContent).toBe("Checking your connection");
    await settle();
    const report = sent.find((s) => s.path === "/api/v1/participant/screening");
    expect(report?.body).toMatchObject({ viewport_width_px: 1280, viewport_height_px: 720, touch_only: false });
    const body = report?.body as Record<string, number>;
    expect(body.round_trip_ms).toBeGreaterThanOrEqual(0);
    expect(body.throughput_mbit_s).toBeGreaterThan(0);
    expect(body.page_time_ms).toBeGreaterThanOrEqual(0);
    expect(root.querySelector("h1")?.textContent).toBe("What you will do");
  });

  it("shows a screened-out Prolific participant why, and the way back to Prolific", async () => {
    const screenedOut = {
      title: "Sorry, this study cannot run here",
      message: "Your connection is not fast enough.",
      failed: ["round_trip" as const, "touch_only" as const],
      prolific: true,
      return_url: "https://app.prolific.com/submissions/complete?cc=SCREENED",
    };
    const { flow, root } = setup(checking(at(1, { status: "screened_out", screened_out: screenedOut })));
    await flow.begin("");
    await settle();
    expect(root.querySelector("h1")?.textContent).toBe("Sorry, this study cannot run here");
    expect(root.textContent).toContain("Your connection is not fast enough.");
    expect([...root.querySelectorAll(".screening-reasons li")].map((li) => li.textContent)).toEqual([
      "Your connection takes too long to answer.",
      "This study needs a mouse or trackpad; it cannot be done on a touch screen only.",
    ]);
    const back = root.querySelector<HTMLAnchorElement>("a.button");
    expect(back?.textContent).toBe("Return to Prolific");
    expect(back?.href).toBe(screenedOut.return_url);
  });

  it("asks a Prolific participant without a return link to return the study, and offers a new try on failure", async () => {
    const screenedOut = { title: "Sorry", message: "No.", failed: [], prolific: true, return_url: null };
    const stopped = setup(() => json(200, at(1, { status: "screened_out", screened_out: screenedOut })));
    await stopped.flow.begin("");
    expect(stopped.root.querySelector(".prolific-return")?.textContent).toContain("Return submission");
    expect(stopped.root.querySelector("a.button")).toBeNull();

    const failing = setup(({ path }) =>
      path.endsWith("/ping") ? json(429, { error: "too_many_checks", detail: "too many connection checks" }) : json(200, at(1)),
    );
    await failing.flow.begin("");
    await settle();
    expect(failing.root.querySelector(".alert")?.textContent).toContain("too many connection checks");
    const again = [...failing.root.querySelectorAll("button")].find((b) => b.textContent === "Check again");
    expect(again?.hidden).toBe(false);
  });
});
