// One page app, two entrances the study server serves index.html at: /s/<slug> (participants) and /admin
// (researchers). Everything else the app is asked for is a not-found message.
import "./styles.css";
import { h } from "./ui/dom";

export type Route = { kind: "participant"; slug: string } | { kind: "admin" } | { kind: "unknown" };

/** Which part of the app a path belongs to. */
export function route(pathname: string): Route {
  const participant = /^\/s\/([a-z0-9][a-z0-9-]{0,62})\/?$/.exec(pathname);
  if (participant?.[1]) return { kind: "participant", slug: participant[1] };
  if (/^\/admin\/?$/.test(pathname)) return { kind: "admin" };
  return { kind: "unknown" };
}

async function start(root: HTMLElement): Promise<void> {
  const where = route(window.location.pathname);
  switch (where.kind) {
    case "participant": {
      const { startParticipant } = await import("./participant/flow");
      startParticipant(root, where.slug);
      break;
    }
    case "admin": {
      const { startDashboard } = await import("./admin/dashboard");
      startDashboard(root);
      break;
    }
    case "unknown":
      root.replaceChildren(
        h("h1", {}, "Page not found"),
        h("p", {}, "Open the study link you were given, or /admin for the researcher dashboard."),
      );
  }
}

const root = document.getElementById("main");
if (root) void start(root);
