// Mounted at the drive-view boundary while the live drive view is not part of the build: it does not
// show or fake a drive. It tells the participant that the drive runs elsewhere and follows the episode's
// status on the server (GET /participant/episodes/{id}), so the page moves on once the server ends it.
import { ApiError, call } from "../api/client";
import type { Episode } from "../api/types";
import { h } from "../ui/dom";
import type { DriveContext, DriveView } from "./boundary";

export const POLL_INTERVAL_MS = 2000;

export function episodeStatusView(context: DriveContext, interval_ms: number = POLL_INTERVAL_MS): DriveView {
  const { page, api, hooks } = context;
  const status = h("p", { class: "drive-status", role: "status" });
  const element = h("div", { class: "drive-host drive-unavailable", "data-episode": page.episode_id }, status);
  let timer: number | null = null;
  let stopped = false;

  const fetchEpisode = (): Promise<Episode> =>
    call(api.GET("/api/v1/participant/episodes/{episode_id}", { params: { path: { episode_id: page.episode_id } } }));

  const poll = async (): Promise<void> => {
    if (stopped) return;
    try {
      const episode = await fetchEpisode();
      if (stopped) return;
      hooks.notice(null);
      if (episode.status === "completed" || episode.status === "abandoned") {
        stopped = true;
        hooks.ended();
        return;
      }
    } catch (error) {
      if (stopped) return;
      hooks.notice(
        error instanceof ApiError ? error.detail : "The server could not be reached; trying again.",
      );
    }
    timer = window.setTimeout(() => void poll(), interval_ms);
  };

  const first = fetchEpisode();
  return {
    element,
    resumable: first.then((episode) => episode.status === "running").catch(() => false),
    start() {
      status.textContent =
        "The live drive view is not included in this version of the study site, so the drive cannot be shown " +
        "here. This page moves on by itself as soon as the server reports the drive as finished.";
      void poll();
    },
    destroy() {
      stopped = true;
      if (timer !== null) window.clearTimeout(timer);
    },
  };
}
