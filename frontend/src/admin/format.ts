// Small formatting rules of the dashboard, kept apart so they can be tested.
import type { Schemas } from "../api/client";

export type ExportTable = Schemas["ExportTableName"];

/** Every table the server exports, in the order the dashboard lists them. */
export const EXPORT_TABLES = [
  "studies",
  "participants",
  "condition_assignments",
  "survey_answers",
  "episodes",
  "ego_frames",
  "step_features",
  "decisions",
  "queries",
  "client_events",
  "entry_links",
] as const satisfies readonly ExportTable[];

// Fails to compile when the server exports a table this list lacks (regenerate the client, then add it).
type Missing = Exclude<ExportTable, (typeof EXPORT_TABLES)[number]>;
const everyTableListed: Missing extends never ? true : never = true;
void everyTableListed;

/** How a participant entered; simulated participants (interject bots) are labelled so nobody takes them for people. */
export function entryText(entryKind: string, isSynthetic: boolean): string {
  return isSynthetic ? `${entryKind}, synthetic (bot)` : entryKind;
}

/** Where a participant is, in words: "Car block 2, drive 3", "Block 1 survey", "Practice", ... */
export function describePage(pageId: string): string {
  const episode = /^block-(\d+)-episode-(\d+)$/.exec(pageId);
  if (episode) return `Block ${episode[1]}, drive ${episode[2]}`;
  const survey = /^block-(\d+)-survey$/.exec(pageId);
  if (survey) return `Block ${survey[1]} survey`;
  const instructions = /^instructions-(\d+)$/.exec(pageId);
  if (instructions) return `Instructions ${instructions[1]}`;
  const names: Record<string, string> = {
    consent: "Consent",
    screening: "Connection check",
    "pre-survey": "Pre-survey",
    practice: "Practice drive",
    "final-survey": "Final survey",
    complete: "Debrief (done)",
  };
  return names[pageId] ?? pageId;
}

/** The connection check's figures: "38 ms, 12.5 Mbit/s, 1280 x 720", with "touch only" and what failed. */
export function screeningText(participant: {
  screening_round_trip_ms?: number | null;
  screening_throughput_mbit_s?: number | null;
  screening_viewport?: string | null;
  screening_touch_only?: boolean | null;
  screening_failed?: string | null;
}): string {
  const rtt = participant.screening_round_trip_ms;
  const rate = participant.screening_throughput_mbit_s;
  if (rtt === null || rtt === undefined || rate === null || rate === undefined) return "—";
  const parts = [`${Math.round(rtt)} ms`, `${rate.toFixed(1)} Mbit/s`, participant.screening_viewport ?? "?"];
  if (participant.screening_touch_only) parts.push("touch only");
  const failed = participant.screening_failed;
  return failed ? `${parts.join(", ")}; failed: ${failed.split(",").join(", ")}` : parts.join(", ");
}

/** "3 active, 1 completed" from counts by status (zeros left out). */
export function countsText(counts: Record<string, number>): string {
  const parts = Object.entries(counts)
    .filter(([, count]) => count > 0)
    .map(([status, count]) => `${count} ${status}`);
  return parts.length > 0 ? parts.join(", ") : "none";
}

export function timeText(iso: string | null | undefined): string {
  if (!iso) return "—";
  const date = new Date(iso);
  return Number.isNaN(date.getTime()) ? iso : date.toLocaleString();
}

export function numberText(value: number | null | undefined, digits = 2): string {
  return value === null || value === undefined ? "—" : value.toFixed(digits);
}

/** Participants seen within ``window_ms`` who are still active: the live sessions. */
export function isLive(participant: { status: string; last_seen_at: string }, now: number, window_ms = 120_000): boolean {
  return participant.status === "active" && now - new Date(participant.last_seen_at).getTime() <= window_ms;
}
