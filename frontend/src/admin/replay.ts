// The replay's pure parts, kept apart so they can be tested: the body of the replay route split into the
// participant's frame messages, and where each query falls among them.
import type { Schemas } from "../api/client";
import { type Frame, FrameKind, parseFrame } from "../drive/protocol";

export type Timeline = Schemas["EpisodeTimelinePublic"];
export type TimelineQuery = Schemas["ReplayQueryPublic"];

/** The replay route's body: each message a u32 big-endian length, then the binary message the live stream sent. */
export function unpackFrames(body: ArrayBuffer): Frame[] {
  const view = new DataView(body);
  const frames: Frame[] = [];
  let offset = 0;
  while (offset < body.byteLength) {
    if (offset + 4 > body.byteLength) throw new Error("the replay's frames end mid-length");
    const length = view.getUint32(offset);
    offset += 4;
    if (offset + length > body.byteLength) throw new Error("the replay's frames end mid-frame");
    frames.push(parseFrame(body.slice(offset, offset + length)));
    offset += length;
  }
  return frames;
}

/** The frame on screen while the query asked before decision step ``step`` waited: the last one before it. */
export function queryFrameIndex(frames: Frame[], step: number): number {
  const first = frames.findIndex((frame) => frame.kind === FrameKind.live && frame.step >= step);
  if (first < 0) return Math.max(0, frames.length - 1);
  return Math.max(0, first - 1);
}

/** Simulated time shown under frame ``index`` [s]: live frame i of step s is the state at s + (i + 1) / 15 s. */
export function frameTime(frame: Frame, rateHz: number): number {
  if (frame.kind !== FrameKind.live) return frame.step;
  return frame.step + (frame.index + 1) / rateHz;
}

/** The answer of a query as the researcher reads it. */
export function answerText(query: TimelineQuery): string {
  if (query.status === "answered" && query.chosen_side) {
    const option = query.chosen_side === "left" ? query.left : query.right;
    return `${query.chosen_side}: ${option.label}`;
  }
  if (query.status === "timed_out") return "none (timed out)";
  return "not answered (the drive stopped here)";
}

export function responseTimeText(query: TimelineQuery): string {
  return query.response_time_ms === null ? "—" : `${(query.response_time_ms / 1000).toFixed(2)} s`;
}
