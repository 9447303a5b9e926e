// The playout buffer's rules (src/drive/playout.ts) and the timing ring (src/drive/timings.ts), tick by tick.
import { describe, expect, it } from "vitest";
import { DEFAULT_PLAYOUT, PlayoutBuffer } from "../src/drive/playout";
import { TimingRing } from "../src/drive/timings";

const CONFIG = { minDepth: 2, maxDepth: 4, slack: 2, relaxAfter: 5 };

/** Ticks ``count`` times and returns what each tick showed. */
function ticks<T>(buffer: PlayoutBuffer<T>, count: number): (T | null)[] {
  return Array.from({ length: count }, () => buffer.tick());
}

describe("PlayoutBuffer", () => {
  it("waits for the target depth, then shows one frame per tick in order", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    buffer.push(1);
    expect(buffer.tick()).toBeNull(); // one frame is not enough to start
    expect(buffer.isPlaying).toBe(false);
    buffer.push(2);
    buffer.push(3);
    expect(ticks(buffer, 3)).toEqual([1, 2, 3]);
  });

  it("absorbs jitter: frames arriving unevenly are shown evenly", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    // arrivals per tick: two, none, one, two, none, one, ... (15 Hz on average, never two ticks late)
    const arrivals = [[0, 1], [], [2], [3, 4], [], [5], [6, 7], [], [8]];
    const shown: (number | null)[] = [];
    for (const batch of arrivals) {
      for (const item of batch) buffer.push(item);
      shown.push(buffer.tick());
    }
    expect(shown).toEqual([0, 1, 2, 3, 4, 5, 6, 7, 8]);
    expect(buffer.underruns).toBe(0);
  });

  it("grows the target by one after each underrun, up to the maximum", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    buffer.push(1);
    buffer.push(2);
    expect(ticks(buffer, 3)).toEqual([1, 2, null]); // ran dry mid-run
    expect(buffer.underruns).toBe(1);
    expect(buffer.target).toBe(3);
    buffer.push(3);
    buffer.push(4);
    expect(buffer.tick()).toBeNull(); // refilling to three
    buffer.push(5);
    expect(ticks(buffer, 4)).toEqual([3, 4, 5, null]);
    expect(buffer.target).toBe(4);
    for (const item of [6, 7, 8, 9]) buffer.push(item);
    expect(ticks(buffer, 5)).toEqual([6, 7, 8, 9, null]);
    expect(buffer.target).toBe(4); // capped
    expect(buffer.underruns).toBe(3);
  });

  it("shrinks the target again after a calm stretch", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    buffer.push(0);
    buffer.push(1);
    ticks(buffer, 3); // an underrun: target 3
    expect(buffer.target).toBe(3);
    let next = 2;
    for (let k = 0; k < 3; k += 1) buffer.push(next++);
    for (let k = 0; k < 5; k += 1) {
      buffer.push(next++); // one in, one out: steady
      expect(buffer.tick()).not.toBeNull();
    }
    expect(buffer.target).toBe(2);
    for (let k = 0; k < 10; k += 1) {
      buffer.push(next++);
      buffer.tick();
    }
    expect(buffer.target).toBe(2); // never below the minimum
  });

  it("skips one frame per tick while far above the target (a burst after a stall), then plays on", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    for (let item = 0; item < 10; item += 1) buffer.push(item);
    // target 2 + slack 2: above 4 queued, one is skipped per tick
    expect(ticks(buffer, 4)).toEqual([1, 3, 5, 6]);
    expect(buffer.skipped).toBe(3);
    expect(buffer.depth).toBe(3);
  });

  it("drains a run that ended (a question) without calling it an underrun, and refills the next one", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    buffer.push(1);
    buffer.endRun(); // the question came before the target was reached: play what there is
    expect(ticks(buffer, 2)).toEqual([1, null]);
    expect(buffer.underruns).toBe(0);
    expect(buffer.target).toBe(2);
    buffer.push(2); // after the answer: a new run waits for the target again
    expect(buffer.tick()).toBeNull();
    buffer.push(3);
    expect(ticks(buffer, 2)).toEqual([2, 3]);
  });

  it("does not skip frames of a run that ended, so the last picture before a question is shown", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    for (let item = 0; item < 8; item += 1) buffer.push(item);
    buffer.endRun();
    expect(ticks(buffer, 9)).toEqual([0, 1, 2, 3, 4, 5, 6, 7, null]);
    expect(buffer.underruns).toBe(0);
  });

  it("drops what is queued on clear (a new connection) and keeps what it learnt", () => {
    const buffer = new PlayoutBuffer<number>(CONFIG);
    buffer.push(1);
    buffer.push(2);
    ticks(buffer, 3); // underrun: target 3
    buffer.push(3);
    buffer.clear();
    expect(buffer.depth).toBe(0);
    expect(buffer.tick()).toBeNull();
    expect(buffer.target).toBe(3);
    expect(buffer.underruns).toBe(1); // an empty buffer after clear is not an underrun
  });

  it("refuses a configuration that cannot work", () => {
    expect(() => new PlayoutBuffer({ ...CONFIG, minDepth: 0 })).toThrow(RangeError);
    expect(() => new PlayoutBuffer({ ...CONFIG, maxDepth: 1 })).toThrow(RangeError);
    expect(() => new PlayoutBuffer({ ...CONFIG, relaxAfter: 0 })).toThrow(RangeError);
    expect(new PlayoutBuffer(DEFAULT_PLAYOUT).target).toBe(2);
  });
});

describe("TimingRing", () => {
  it("keeps the newest marks, oldest first", () => {
    const ring = new TimingRing(3);
    for (let t = 0; t < 5; t += 1) ring.mark({ kind: "frame", t, run: 0 });
    expect(ring.entries().map((mark) => mark.t)).toEqual([2, 3, 4]);
    ring.clear();
    expect(ring.entries()).toEqual([]);
    ring.mark({ kind: "ack", t: 9, run: 1, queryId: "q1-0" });
    expect(ring.entries()).toEqual([{ kind: "ack", t: 9, run: 1, queryId: "q1-0" }]);
    expect(() => new TimingRing(0)).toThrow(RangeError);
  });
});
