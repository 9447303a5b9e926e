// What the participant saw and when, by performance.now(): each live frame drawn, each question's arrival,
// its previews becoming playable, each answer sent and its acknowledgement. Kept in a small ring buffer (the
// newest 4096 marks, a few drives' worth) on `window.interjectDriveTimings`, always on: the network bench
// (backend/bench/network.py) and the browser tests read it; nothing is sent anywhere.

export type TimingKind = "frame" | "query" | "previews" | "answer" | "ack";

export interface TimingMark {
  kind: TimingKind;
  /** performance.now() [ms]. */
  t: number;
  /** The run of the stream the mark belongs to (a question or a new connection starts the next). */
  run: number;
  step?: number;
  index?: number;
  queryId?: string;
  /** How live frames were shown: "buffer" (the playout clock) or "arrival" (drawn as they came). */
  playout?: string;
}

export class TimingRing {
  private readonly marks: TimingMark[] = [];
  private next = 0;

  constructor(readonly capacity = 4096) {
    if (capacity < 1) throw new RangeError("a timing ring holds at least one mark");
  }

  mark(mark: TimingMark): void {
    if (this.marks.length < this.capacity) this.marks.push(mark);
    else this.marks[this.next] = mark;
    this.next = (this.next + 1) % this.capacity;
  }

  /** The marks kept, oldest first. */
  entries(): TimingMark[] {
    if (this.marks.length < this.capacity) return [...this.marks];
    return [...this.marks.slice(this.next), ...this.marks.slice(0, this.next)];
  }

  clear(): void {
    this.marks.length = 0;
    this.next = 0;
  }
}

declare global {
  interface Window {
    interjectDriveTimings?: TimingRing;
  }
}

/** The page's ring (made on first use and placed on window). */
export function driveTimings(): TimingRing {
  window.interjectDriveTimings ??= new TimingRing();
  return window.interjectDriveTimings;
}

/** The clock the marks use. */
export function timingNow(): number {
  return performance.now();
}
