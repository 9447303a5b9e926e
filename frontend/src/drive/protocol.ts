// The episode WebSocket's messages as the browser handles them. Types are generated from the server's
// committed JSON Schema (backend/server/ws/stream.schema.json -> messages.d.ts, `npm run api`); this module
// reads binary frames (a 12-byte header, then the image), checks incoming text messages and builds outgoing
// ones.
import type { components } from "./messages";

type Schemas = components["schemas"];
export type ServerMessage = Schemas["ServerMessage"];
export type ClientMessage = Schemas["ClientMessage"];
export type HelloMessage = Schemas["HelloMessage"];
export type ActionMessage = Schemas["ActionMessage"];
export type QueryMessage = Schemas["QueryMessage"];
export type QueryOption = Schemas["QueryOption"];
export type AnswerMessage = Schemas["AnswerMessage"];
export type EventMessage = Schemas["EventMessage"];
export type EpisodeEndMessage = Schemas["EpisodeEndMessage"];
export type Side = QueryOption["side"];

export const PROTOCOL_VERSION = 2;
export const FRAME_HEADER_BYTES = 12;

/** What a binary frame shows (the schema's x-frame-kinds). */
export const FrameKind = { live: 0, preview_left: 1, preview_right: 2, still: 3 } as const;
export type FrameKindValue = (typeof FrameKind)[keyof typeof FrameKind];

export interface Frame {
  kind: FrameKindValue;
  /** Frame within its step (live) or its clip (previews). */
  index: number;
  step: number;
  /** The query's sub-index for previews, else 0. */
  sub: number;
  image: Blob;
}

export class ProtocolError extends Error {
  override name = "ProtocolError";
}

/** A binary message: big-endian version u8, kind u8, index u16, step u32, sub u16, reserved u16, image. */
export function parseFrame(data: ArrayBuffer, mimeType = "image/png"): Frame {
  if (data.byteLength < FRAME_HEADER_BYTES) throw new ProtocolError(`frame of ${data.byteLength} bytes`);
  const view = new DataView(data);
  const version = view.getUint8(0);
  if (version !== PROTOCOL_VERSION) throw new ProtocolError(`frame of protocol version ${version}`);
  const kind = view.getUint8(1);
  if (kind > FrameKind.still) throw new ProtocolError(`unknown frame kind ${kind}`);
  return {
    kind: kind as FrameKindValue,
    index: view.getUint16(2),
    step: view.getUint32(4),
    sub: view.getUint16(8),
    image: new Blob([data.slice(FRAME_HEADER_BYTES)], { type: mimeType }),
  };
}

const SERVER_TYPES = new Set<ServerMessage["type"]>([
  "hello",
  "action",
  "query",
  "answer_ack",
  "query_timeout",
  "episode_end",
  "error",
]);

/** A text message from the server, by its type; anything else is a ProtocolError. */
export function parseServerMessage(text: string): ServerMessage {
  let value: unknown;
  try {
    value = JSON.parse(text);
  } catch {
    throw new ProtocolError("a message that is not JSON");
  }
  if (typeof value !== "object" || value === null || !("type" in value)) {
    throw new ProtocolError("a message without a type");
  }
  const type = (value as { type: unknown }).type;
  if (typeof type !== "string" || !SERVER_TYPES.has(type as ServerMessage["type"])) {
    throw new ProtocolError(`unknown message type ${String(type)}`);
  }
  if (type === "hello" && (value as { protocol_version?: unknown }).protocol_version !== PROTOCOL_VERSION) {
    throw new ProtocolError("the server speaks another protocol version");
  }
  return value as ServerMessage;
}

export function authMessage(token: string): ClientMessage {
  return { type: "auth", token, protocol_version: PROTOCOL_VERSION };
}

export function startMessage(): ClientMessage {
  return { type: "start" };
}

/** The answer to a query; its id doubles as the idempotency key, so a resend is a no-op on the server. */
export function answerMessage(queryId: string, side: Side, shownAtMs: number, answeredAtMs: number): AnswerMessage {
  return {
    type: "answer",
    query_id: queryId,
    side,
    shown_at_ms: shownAtMs,
    answered_at_ms: Math.max(answeredAtMs, shownAtMs),
    answer_id: queryId,
  };
}

/** The WebSocket URL of an episode's stream on the page's own server. */
export function streamUrl(origin: string, episodeId: string): string {
  const url = new URL(`/api/v1/participant/episodes/${episodeId}/stream`, origin);
  url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
  return url.toString();
}

/** How a close code is handled: reconnect, stop with a message, or the drive is over elsewhere. */
export type CloseAction = "done" | "reconnect" | "ended_elsewhere" | "taken_over" | "session_lost" | "fatal";
/** The server's close codes and the reasons it tells closes apart by (the schema's CloseCode, CloseReason). */
export type CloseCode = Schemas["CloseCode"];
export type CloseReason = Schemas["CloseReason"];

/**
 * What the browser does on each close reason (the text before ": " in a close reason). A Record over the
 * generated type: tsc fails when the server adds a reason this table lacks, or when it names one the server
 * does not know; tests/server/ws/test_close_contract.py reads the same keys from the Python side.
 */
export const REASON_ACTIONS: Record<CloseReason, CloseAction> = {
  episode_end: "done",
  episode_taken_over: "taken_over",
  episode_busy: "reconnect", // another connection's lease runs out soon
  model_changed: "fatal",
  unavailable: "reconnect",
  auth_timeout: "fatal",
  simulation_failed: "reconnect",
};

/** What it does on a close code whose reason is none of those (a refusal's own error code). */
export const CODE_ACTIONS: Partial<Record<CloseCode, CloseAction>> = {
  4400: "fatal",
  4401: "session_lost",
  4404: "fatal",
  4408: "fatal",
  4409: "ended_elsewhere", // the drive is over, or the study moved past its page
  4413: "fatal",
  4422: "fatal",
};

function isCloseReason(text: string): text is CloseReason {
  return Object.hasOwn(REASON_ACTIONS, text);
}

export function closeAction(code: number, reason: string): CloseAction {
  const prefix = reason.split(":", 1)[0] ?? "";
  if (isCloseReason(prefix)) return REASON_ACTIONS[prefix];
  return CODE_ACTIONS[code as CloseCode] ?? "reconnect"; // 1006 (lost), 1011, 1012/1013 (restart, try again), ...
}
