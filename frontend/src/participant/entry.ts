// How a browser comes in: Prolific's URL parameters, a one-time link's #code= (or an older link's ?code=),
// or nothing (anonymous). The server puts codes in the fragment, which browsers never send: no server or
// proxy log holds them; once entered, the flow takes the code out of the address bar and history too.
import type { EntryRequest } from "../api/types";

export interface UrlEntry {
  request: EntryRequest;
  /** Identifies the entry, so a stored token is reused only for the same person's link. */
  key: string;
}

/** The entry a study URL's query string (or, for a link code, its fragment) asks for, or null when it names none. */
export function entryFromUrl(search: string, hash = ""): UrlEntry | null {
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
  const code = new URLSearchParams(hash.replace(/^#/, "")).get("code") ?? params.get("code");
  if (code !== null) return { request: { link_code: code }, key: `code:${code}` };
  return null;
}

/** ``href`` without a link code in its query or fragment (what the address bar keeps after entering). */
export function withoutCode(href: string): string {
  const url = new URL(href);
  url.searchParams.delete("code");
  const fragment = new URLSearchParams(url.hash.replace(/^#/, ""));
  fragment.delete("code");
  url.hash = fragment.toString();
  return url.toString();
}

export const ANONYMOUS: UrlEntry = { request: {}, key: "anonymous" };
