// The dashboard's replay parts: the replay route's body split into frame messages, where queries fall,
// and the watch view's close texts.
import { describe, expect, it } from "vitest";
import { answerText, frameTime, queryFrameIndex, responseTimeText, unpackFrames } from "../src/admin/replay";
import { closeText, watchUrl } from "../src/admin/watch";
import { FrameKind } from "../src/drive/protocol";

/** One binary message as the live stream sends it: the 12-byte header, then ``image``. */
function message(kind: number, index: number, step: number, image: number[]): Uint8Array {
  const bytes = new Uint8Array(12 + image.length);
  const view = new DataView(bytes.buffer);
  view.setUint8(0, 2);
  view.setUint8(1, kind);
  view.setUint16(2, index);
  view.setUint32(4, step);
  bytes.set(image, 12);
  return bytes;
}

function body(messages: Uint8Array[]): ArrayBuffer {
  const total = messages.reduce((sum, m) => sum + 4 + m.length, 0);
  const out = new Uint8Array(total);
  let offset = 0;
  for (const m of messages) {
    new DataView(out.buffer).setUint32(offset, m.length);
    out.set(m, offset + 4);
    offset += 4 + m.length;
  }
  return out.buffer;
}

const query = {
  query_id: "q1-0",
  step: 1,
  sub: 0,
  t_s: 1,
  left: { action: "lane_left", label: "Change to the left lane" },
  right: { action: "faster", label: "Speed up" },
  status: "answered" as const,
  chosen_side: "right" as const,
  chosen_action: "faster",
  response_time_ms: 1234,
};

describe("unpackFrames", () => {
  it("splits the body into the stream's messages, images intact", () => {
    const frames = unpackFrames(body([message(FrameKind.still, 0, 0, [1, 2]), message(FrameKind.live, 3, 2, [9])]));
    expect(frames.map((f) => [f.kind, f.index, f.step])).toEqual([
      [FrameKind.still, 0, 0],
      [FrameKind.live, 3, 2],
    ]);
    expect(frames.map((f) => [f.image.size, f.image.type])).toEqual([
      [2, "image/png"],
      [1, "image/png"],
    ]);
  });

  it("refuses a truncated body", () => {
    const whole = new Uint8Array(body([message(FrameKind.live, 0, 0, [1, 2, 3])]));
    expect(() => unpackFrames(whole.slice(0, whole.length - 1).buffer)).toThrow(/mid-frame/);
    expect(() => unpackFrames(whole.slice(0, 2).buffer)).toThrow(/mid-length/);
  });
});

describe("the query timeline", () => {
  const frames = unpackFrames(
    body([message(FrameKind.still, 0, 0, [0]), ...[0, 1].flatMap((step) => [0, 1].map((i) => message(FrameKind.live, i, step, [i])))]),
  );

  it("shows a query at the picture on screen before its step's frames", () => {
    expect(queryFrameIndex(frames, 0)).toBe(0); // asked before the first step: the first picture
    expect(queryFrameIndex(frames, 1)).toBe(2); // the last frame of step 0
    expect(queryFrameIndex(frames, 7)).toBe(frames.length - 1); // asked when the drive stopped
    expect(frameTime(frames[3]!, 15)).toBeCloseTo(1 + 1 / 15);
  });

  it("says the answer and the response time as the researcher reads them", () => {
    expect(answerText(query)).toBe("right: Speed up");
    expect(responseTimeText(query)).toBe("1.23 s");
    expect(answerText({ ...query, status: "timed_out", chosen_side: null })).toBe("none (timed out)");
    expect(responseTimeText({ ...query, response_time_ms: null })).toBe("—");
  });
});

describe("the watch view", () => {
  it("connects to the admin watch socket and explains closes", () => {
    expect(watchUrl("https://study.example", "ab12")).toBe("wss://study.example/api/v1/admin/episodes/ab12/watch");
    expect(closeText(4409, "other_instance: the drive runs on another server instance (h:1:x)")).toMatch(/another server instance/);
    expect(closeText(4409, "not_running: the drive has ended (completed); watch its replay")).toBe(
      "Not running: the drive has ended (completed); watch its replay",
    );
    expect(closeText(1000, "episode_end")).toBe("The drive has ended.");
    expect(closeText(4401, "unknown_token: wrong admin token")).toBe("The admin token was not accepted.");
  });
});
