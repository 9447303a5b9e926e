// The connection and device check's measurement: round trips and throughput against the study server (its
// token-scoped ping and fixed-size download), the viewport, and whether the device has only a touch screen.
// The server compares the report with the protocol's thresholds; nothing is decided here.
import { type Api, call } from "../api/client";
import type { Schemas } from "../api/client";
import { isTouchOnly } from "../ui/device";

export type ScreeningReport = Omit<Schemas["ScreeningReportCreate"], "page_time_ms">;

export const PINGS = 5;
/** Shortest transfer time the throughput is computed over: a loopback download can finish within a tick. */
const MIN_TRANSFER_MS = 1;

export interface Clock {
  now(): number;
}

export interface DeviceFacts {
  width: number;
  height: number;
  touchOnly: boolean;
}

/** The median of a non-empty list (the round trip: robust to one slow first request). */
export function median(values: number[]): number {
  const sorted = [...values].sort((a, b) => a - b);
  const middle = Math.floor(sorted.length / 2);
  return sorted.length % 2 === 1 ? (sorted[middle] ?? 0) : ((sorted[middle - 1] ?? 0) + (sorted[middle] ?? 0)) / 2;
}

/**
 * Throughput of a download of ``bytes`` that took ``elapsedMs`` in all, one round trip of it spent asking
 * (the request and the first byte), not transferring [Mbit/s].
 */
export function throughputMbitS(bytes: number, elapsedMs: number, roundTripMs: number): number {
  const transferMs = Math.max(elapsedMs - roundTripMs, MIN_TRANSFER_MS);
  return (bytes * 8) / (transferMs * 1000);
}

/** This browser's viewport and pointer: touch-only means a touch screen and no fine pointer (mouse, trackpad). */
export function deviceFacts(): DeviceFacts {
  return { width: Math.round(window.innerWidth), height: Math.round(window.innerHeight), touchOnly: isTouchOnly() };
}

/** Measure against the server: ``PINGS`` pings (their median), then the download; throws an ApiError on failure. */
export async function measure(
  api: Api,
  device: DeviceFacts = deviceFacts(),
  clock: Clock = performance,
): Promise<ScreeningReport> {
  const trips: number[] = [];
  for (let index = 0; index < PINGS; index += 1) {
    const sent = clock.now();
    await call(api.GET("/api/v1/participant/screening/ping"));
    trips.push(clock.now() - sent);
  }
  const roundTrip = median(trips);
  const started = clock.now();
  const body = await call(api.GET("/api/v1/participant/screening/download", { parseAs: "arrayBuffer" }));
  const elapsed = clock.now() - started;
  const bytes = body.byteLength;
  return {
    round_trip_ms: Math.round(roundTrip * 10) / 10,
    throughput_mbit_s: Math.round(throughputMbitS(bytes, elapsed, roundTrip) * 1000) / 1000,
    viewport_width_px: device.width,
    viewport_height_px: device.height,
    touch_only: device.touchOnly,
  };
}
