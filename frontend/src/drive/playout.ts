// The live stream's playout buffer: frames are shown on a steady clock (one per tick, 15 Hz) from a small
// queue instead of as they arrive, so network jitter and short stalls do not reach the screen. The queue's
// target depth adapts: it starts small (little delay), grows by one frame after each underrun (the queue ran
// dry mid-run) and shrinks by one after a calm stretch; a queue that has grown well past the target (a burst
// after a stall) skips one frame per tick until it is back, so the delay does not pile up.
//
// A run is a stretch the server streams without pausing: it ends at a question (the server stops until the
// answer) or a new connection. The end of a run is told (endRun), so draining it is not an underrun, and the
// next run fills up to the target before it plays.

export interface PlayoutConfig {
  /** Frames queued before a run starts playing, at least [frames]. */
  minDepth: number;
  /** The most the target grows to after underruns [frames]. */
  maxDepth: number;
  /** Frames above the target before one is skipped per tick [frames]. */
  slack: number;
  /** Ticks played without an underrun before the target shrinks by one. */
  relaxAfter: number;
}

/** 2 frames (133 ms at 15 Hz) to start, up to 8 (533 ms); shrinks after 10 s without an underrun. */
export const DEFAULT_PLAYOUT: PlayoutConfig = { minDepth: 2, maxDepth: 8, slack: 4, relaxAfter: 150 };

export class PlayoutBuffer<T> {
  private readonly queue: T[] = [];
  private targetDepth: number;
  private playing = false;
  private runEnded = false;
  private calm = 0;
  /** Ticks that found the queue empty in the middle of a run. */
  underruns = 0;
  /** Frames dropped to catch up after a burst. */
  skipped = 0;

  constructor(private readonly config: PlayoutConfig = DEFAULT_PLAYOUT) {
    if (config.minDepth < 1 || config.maxDepth < config.minDepth || config.slack < 0 || config.relaxAfter < 1) {
      throw new RangeError("playout: need 1 <= minDepth <= maxDepth, slack >= 0, relaxAfter >= 1");
    }
    this.targetDepth = config.minDepth;
  }

  /** Frames waiting to be shown. */
  get depth(): number {
    return this.queue.length;
  }

  /** Frames a run queues before it plays (and the depth the queue is steered to). */
  get target(): number {
    return this.targetDepth;
  }

  /** Whether the clock is taking frames off the queue (false while filling up). */
  get isPlaying(): boolean {
    return this.playing;
  }

  /** A frame of the current run arrived (in stream order). */
  push(item: T): void {
    this.runEnded = false; // the next run follows straight on from what is still queued
    this.queue.push(item);
  }

  /** The server paused (a question) or the drive ended: what is queued plays out, and running dry then is no
   * underrun. */
  endRun(): void {
    this.runEnded = true;
    if (this.queue.length === 0) this.playing = false;
  }

  /** Drops everything queued (a new connection resumes elsewhere); the target stays what it learnt. */
  clear(): void {
    this.queue.length = 0;
    this.playing = false;
    this.runEnded = false;
  }

  /** One clock tick: the frame to show now, or null (filling up, paused, or an underrun). */
  tick(): T | null {
    if (!this.playing) {
      // A run that already ended plays whatever it has; a new one waits for the target depth.
      if (this.queue.length === 0 || (!this.runEnded && this.queue.length < this.targetDepth)) return null;
      this.playing = true;
    }
    if (this.queue.length === 0) {
      this.playing = false;
      if (!this.runEnded) {
        this.underruns += 1;
        this.targetDepth = Math.min(this.config.maxDepth, this.targetDepth + 1);
        this.calm = 0;
      }
      return null;
    }
    this.calm += 1;
    if (this.calm >= this.config.relaxAfter) {
      this.calm = 0;
      this.targetDepth = Math.max(this.config.minDepth, this.targetDepth - 1);
    }
    if (!this.runEnded && this.queue.length > this.targetDepth + this.config.slack) {
      this.queue.shift();
      this.skipped += 1;
    }
    const item = this.queue.shift() as T;
    if (this.queue.length === 0 && this.runEnded) this.playing = false;
    return item;
  }
}
