// How a browser comes in: Prolific's URL parameters, a one-time link's ?code=, or nothing (anonymous).
import type { EntryRequest } from "../api/types";

export interface UrlEntry {
  request: EntryRequest;
  /** Identifies the entry, so a stored token is reused only for the same person's link. */
  key: string;
}

/** The entry a study URL's query string asks for, or null when it names none. */
export function entryFromUrl(search: string): UrlEntry | null {
  const params = new URLSearchParams(search);
  const pid = params.get("PROLIFIC_PID");
  const study = params.get("STUDY_ID");
  const session = params.get("SESSION_ID");
  if (pid !== null || study !== null || session !== null) {
    const request: EntryRequest = {};
    if (pid !== null) request.prolific_pid = pid;
    if (study !== null) request.study_id = study;
    if (session !== null) request.session_id = session;
    return { request, key: `prolific:${pid ?? ""}:${study ?? ""}:${session ?? ""}` };
  }
  const code = params.get("code");
  if (code !== null) return { request: { link_code: code }, key: `code:${code}` };
  return null;
}

export const ANONYMOUS: UrlEntry = { request: {}, key: "anonymous" };
