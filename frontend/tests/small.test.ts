// Entry parsing, client-event batching, the countdown, the progress bar and the dashboard's wording.
import { describe, expect, it } from "vitest";
import { EXPORT_TABLES, countsText, describePage, entryText, isLive, screeningText } from "../src/admin/format";
import type { ClientEvent } from "../src/api/types";
import { entryFromUrl, withoutCode } from "../src/participant/entry";
import { EventLog, eventId } from "../src/participant/events";
import { type CountdownClock, countdown } from "../src/ui/countdown";
import { progressText } from "../src/ui/progress";

describe("entryFromUrl", () => {
  it("reads Prolific's three parameters", () => {
    expect(entryFromUrl("?PROLIFIC_PID=abc&STUDY_ID=s1&SESSION_ID=x9")).toEqual({
      request: { prolific_pid: "abc", study_id: "s1", session_id: "x9" },
      key: "prolific:abc:s1:x9",
    });
  });

  it("passes an incomplete Prolific link on for the server to refuse clearly", () => {
    expect(entryFromUrl("?PROLIFIC_PID=abc")?.request).toEqual({ prolific_pid: "abc" });
  });

  it("reads a one-time link's code, and nothing from a bare link", () => {
    expect(entryFromUrl("?code=Zx_9-abcdEF")).toEqual({ request: { link_code: "Zx_9-abcdEF" }, key: "code:Zx_9-abcdEF" });
    expect(entryFromUrl("")).toBeNull();
    expect(entryFromUrl("?utm_source=mail")).toBeNull();
  });

  it("reads the code from the fragment, where the server's links carry it (never sent, never logged)", () => {
    expect(entryFromUrl("", "#code=Zx_9-abcdEF")).toEqual({ request: { link_code: "Zx_9-abcdEF" }, key: "code:Zx_9-abcdEF" });
    expect(entryFromUrl("", "#other=1")).toBeNull();
  });

  it("takes a link code out of a URL and leaves the rest", () => {
    expect(withoutCode("https://s.example/s/demo#code=Zx_9-abcdEF")).toBe("https://s.example/s/demo");
    expect(withoutCode("https://s.example/s/demo?code=abcdefgh&lang=de")).toBe("https://s.example/s/demo?lang=de");
    expect(withoutCode("https://s.example/s/demo?PROLIFIC_PID=p")).toBe("https://s.example/s/demo?PROLIFIC_PID=p");
  });
});

describe("EventLog", () => {
  it("gives every event its own id in the server's pattern", () => {
    const ids = new Set(Array.from({ length: 50 }, eventId));
    expect(ids.size).toBe(50);
    for (const id of ids) expect(id).toMatch(/^[0-9a-f]{24}$/);
  });

  it("sends queued events in one batch and keeps them when sending fails", async () => {
    const batches: ClientEvent[][] = [];
    let fail = true;
    const log = new EventLog(
      async (events) => {
        batches.push(events);
        if (fail) throw new Error("offline");
      },
      () => 1_700_000_000_000,
    );
    log.record("page_view", { pageId: "consent" });
    log.record("blur", { pageId: "block-1-episode-1", episodeId: "0123456789abcdef01234567" }, { reason: "tab" });
    await log.flush();
    expect(log.pending).toBe(2);
    fail = false;
    await log.flush();
    expect(log.pending).toBe(0);
    expect(batches).toHaveLength(2);
    expect(batches[1]).toEqual(batches[0]); // the same ids again: the server stores each once
    expect(batches[1]?.[1]).toMatchObject({
      kind: "blur",
      page_id: "block-1-episode-1",
      episode_id: "0123456789abcdef01234567",
      client_time_ms: 1_700_000_000_000,
      detail: { reason: "tab" },
    });
    await log.flush();
    expect(batches).toHaveLength(2);
  });
});

function fakeClock(): CountdownClock & { advance(ms: number): void } {
  let now = 0;
  let timers: { at: number; callback: () => void; handle: number }[] = [];
  let next = 1;
  return {
    now: () => now,
    setTimeout(callback, ms) {
      timers.push({ at: now + ms, callback, handle: next });
      next += 1;
      return next - 1;
    },
    clearTimeout(handle) {
      timers = timers.filter((timer) => timer.handle !== handle);
    },
    advance(ms) {
      const end = now + ms;
      for (;;) {
        const due = timers.filter((timer) => timer.at <= end).sort((a, b) => a.at - b.at)[0];
        if (!due) break;
        timers = timers.filter((timer) => timer !== due);
        now = due.at;
        due.callback();
      }
      now = end;
    },
  };
}

describe("countdown", () => {
  it("ticks each whole second, then is done", () => {
    const clock = fakeClock();
    const ticks: number[] = [];
    let done = 0;
    countdown(3, (n) => ticks.push(n), () => (done += 1), clock);
    expect(ticks).toEqual([3]);
    clock.advance(1500);
    expect(ticks).toEqual([3, 2]);
    clock.advance(1600);
    expect(ticks).toEqual([3, 2, 1]);
    expect(done).toBe(1);
  });

  it("stops when cancelled", () => {
    const clock = fakeClock();
    let done = 0;
    countdown(2, () => undefined, () => (done += 1), clock).cancel();
    clock.advance(5000);
    expect(done).toBe(0);
  });
});

describe("progressText", () => {
  it("runs from 0 on the first page to 1 on the last", () => {
    expect(progressText({ index: 0, total: 10 })).toEqual({ fraction: 0, label: "Step 1 of 10" });
    expect(progressText({ index: 9, total: 10 })).toEqual({ fraction: 1, label: "Step 10 of 10" });
    expect(progressText({ index: 12, total: 10 }).fraction).toBe(1);
  });
});

describe("dashboard wording", () => {
  it("says where a participant is", () => {
    expect(describePage("block-2-episode-3")).toBe("Block 2, drive 3");
    expect(describePage("block-1-survey")).toBe("Block 1 survey");
    expect(describePage("pre-survey")).toBe("Pre-survey");
    expect(describePage("complete")).toBe("Debrief (done)");
    expect(describePage("screening")).toBe("Connection check");
  });

  it("labels simulated participants as synthetic", () => {
    expect(entryText("link", true)).toBe("link, synthetic (bot)");
    expect(entryText("prolific", false)).toBe("prolific");
  });

  it("gives the connection check's figures, and what failed", () => {
    expect(screeningText({})).toBe("—");
    const passed = { screening_round_trip_ms: 37.6, screening_throughput_mbit_s: 12.46, screening_viewport: "1280 x 720" };
    expect(screeningText({ ...passed, screening_touch_only: false, screening_failed: null })).toBe("38 ms, 12.5 Mbit/s, 1280 x 720");
    expect(
      screeningText({ ...passed, screening_touch_only: true, screening_failed: "round_trip,touch_only" }),
    ).toBe("38 ms, 12.5 Mbit/s, 1280 x 720, touch only; failed: round_trip, touch_only");
  });

  it("counts by status without zeros", () => {
    expect(countsText({ active: 2, completed: 0, dropped: 1 })).toBe("2 active, 1 dropped");
    expect(countsText({})).toBe("none");
  });

  it("calls active participants seen in the last two minutes live", () => {
    const now = Date.parse("2026-01-01T12:00:00Z");
    expect(isLive({ status: "active", last_seen_at: "2026-01-01T11:59:00Z" }, now)).toBe(true);
    expect(isLive({ status: "active", last_seen_at: "2026-01-01T11:57:00Z" }, now)).toBe(false);
    expect(isLive({ status: "completed", last_seen_at: "2026-01-01T11:59:59Z" }, now)).toBe(false);
  });

  it("lists every exported table once", () => {
    expect(new Set(EXPORT_TABLES).size).toBe(EXPORT_TABLES.length);
  });
});
