// The boundary between the episode page and the live drive view.
//
// The episode page owns what comes before the drive (what the drive is, the "Start" button, the countdown)
// and what comes after (the next page). A DriveView owns the drive itself: it is mounted when the page
// opens (so it can connect while the participant reads), started when the countdown ends, and reports
// the drive's end. The live view (./live.ts: canvas at 15 fps, questions with preview clips, reconnection)
// implements it over the episode WebSocket; tests mount their own.
import type { Api } from "../api/client";
import type { EpisodePage } from "../api/types";

export interface DriveHooks {
  /** The drive is over on the server (completed or abandoned); the page moves on. */
  ended(): void;
  /** Something the participant should know about (lost connection, refused answer). */
  notice(message: string | null): void;
}

export interface DriveContext {
  page: EpisodePage;
  api: Api;
  /** The participant's bearer token (for the WebSocket's first message). */
  token: string;
  hooks: DriveHooks;
}

export interface DriveView {
  /** What the view shows; the episode page places it below the countdown. */
  element: HTMLElement;
  /** Whether the drive already ran on an earlier visit (then the page resumes it without a countdown). */
  resumable: Promise<boolean>;
  /** The countdown is over (or skipped on resume): drive. */
  start(): void;
  /** The page goes away: close connections and timers. */
  destroy(): void;
}

export type DriveMount = (context: DriveContext) => DriveView;
