// Client events (page views, focus, visibility, resizes) queued and sent in batches to
// POST /participant/events. Each event has its own id, so a batch that is sent again after a failure is
// stored once; a failed batch stays queued for the next flush.
import type { ClientEvent } from "../api/types";

export type EventKind = ClientEvent["kind"];
const MAX_BATCH = 100;
const MAX_QUEUE = 1000;

/** A random id of 24 hex digits (crypto.getRandomValues works outside secure contexts too). */
export function eventId(): string {
  const bytes = new Uint8Array(12);
  crypto.getRandomValues(bytes);
  return Array.from(bytes, (byte) => byte.toString(16).padStart(2, "0")).join("");
}

export interface EventPlace {
  pageId?: string | null;
  episodeId?: string | null;
}

export class EventLog {
  private queue: ClientEvent[] = [];
  private sending: Promise<void> | null = null;

  constructor(
    private readonly send: (events: ClientEvent[]) => Promise<unknown>,
    private readonly now: () => number = () => Date.now(),
  ) {}

  get pending(): number {
    return this.queue.length;
  }

  record(kind: EventKind, where: EventPlace = {}, detail?: ClientEvent["detail"]): void {
    const event: ClientEvent = { event_id: eventId(), kind, client_time_ms: this.now() };
    if (where.pageId) event.page_id = where.pageId;
    if (where.episodeId) event.episode_id = where.episodeId;
    if (detail) event.detail = detail;
    this.queue.push(event);
    if (this.queue.length > MAX_QUEUE) this.queue.splice(0, this.queue.length - MAX_QUEUE);
  }

  /** Send what is queued (one batch at a time); failures keep the events for the next call. */
  flush(): Promise<void> {
    if (this.sending) return this.sending;
    if (this.queue.length === 0) return Promise.resolve();
    const batch = this.queue.slice(0, MAX_BATCH);
    this.sending = this.send(batch)
      .then(() => {
        const sent = new Set(batch.map((event) => event.event_id));
        this.queue = this.queue.filter((event) => !sent.has(event.event_id));
      })
      .catch(() => undefined)
      .finally(() => {
        this.sending = null;
      });
    return this.sending;
  }
}
