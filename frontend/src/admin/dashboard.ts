// The researcher dashboard at /admin: the admin token (kept in sessionStorage), the studies, and for the
// chosen study its balance of condition orders, live sessions, participants and drop-outs, questions asked
// per condition, Likert means, one-time links (pilot links too: their participants are listed and counted
// apart), its drives (each stored one can be replayed, a running one watched live: player.ts, watch.ts), and
// downloads of every export and the data dictionary.
import { type Api, ApiError, type Schemas, call, createApi } from "../api/client";
import { loadAdminToken, saveAdminToken } from "../storage";
import { type Child, h } from "../ui/dom";
import {
  EXPORT_TABLES,
  type ExportTable,
  countsText,
  describePage,
  entryText,
  isLive,
  numberText,
  screeningText,
  timeText,
} from "./format";
import { type LinkDraft, emptyLinkDraft, linkFields } from "./links";
import { ReplayPlayer } from "./player";
import { LiveWatch } from "./watch";

const REFRESH_MS = 10_000;

type Study = Schemas["StudyAdminPublic"];
type Detail = Schemas["StudyDetailPublic"];
type Participant = Schemas["ParticipantAdminPublic"];
type Summary = Schemas["StudySummaryPublic"];
type Dictionary = Schemas["DataDictionaryPublic"];
type Drive = Schemas["EpisodeAdminPublic"];

interface Loaded {
  studies: Study[];
  detail: Detail | null;
  participants: Participant[];
  summary: Summary | null;
  drives: Drive[];
}

function table(caption: string, headers: string[], rows: Child[][], empty = "None yet."): HTMLElement {
  if (rows.length === 0) return h("p", { class: "empty" }, `${caption}: ${empty}`);
  return h(
    "div",
    { class: "table-wrap" },
    h(
      "table",
      {},
      h("caption", {}, caption),
      h("thead", {}, h("tr", {}, ...headers.map((header) => h("th", { scope: "col" }, header)))),
      h("tbody", {}, ...rows.map((cells) => h("tr", {}, ...cells.map((cell) => h("td", {}, cell))))),
    ),
  );
}

function section(title: string, id: string, ...children: Child[]): HTMLElement {
  return h("section", { class: "panel", "aria-labelledby": id }, h("h2", { id }, title), ...children);
}

/** Save a downloaded file under ``filename`` (the export routes need the token, so no plain links). */
function save(blob: Blob, filename: string): void {
  const url = URL.createObjectURL(blob);
  const link = h("a", { href: url, download: filename, hidden: true });
  document.body.append(link);
  link.click();
  link.remove();
  window.setTimeout(() => URL.revokeObjectURL(url), 60_000);
}

export class Dashboard {
  token: string | null = loadAdminToken();
  private selected: string | null = null;
  private dictionary: Dictionary | null = null;
  private timer: number | null = null;
  private status: HTMLElement = h("p");
  private alert: HTMLElement = h("div");
  private newLinks: Schemas["LinkPublic"][] = [];
  /** The links form's entries, kept across redraws (the periodic refresh rebuilds the form). */
  private linkDraft: LinkDraft = emptyLinkDraft();
  /** The open replay or live view; kept across redraws (the same element goes back in). */
  private viewer: ReplayPlayer | LiveWatch | null = null;
  private readonly api: Api;

  constructor(
    private readonly root: HTMLElement,
    api?: Api,
  ) {
    this.api = api ?? createApi({ baseUrl: window.location.origin, token: () => this.token });
  }

  begin(): void {
    if (this.token) void this.refresh(true);
    else this.showLogin(null);
  }

  private showLogin(message: string | null): void {
    this.stopTimer();
    const input = h("input", {
      id: "admin-token",
      name: "token",
      type: "password",
      autocomplete: "off",
      required: true,
      "aria-describedby": "admin-token-hint",
    });
    const alert = h("div", { class: "alert", role: "alert", hidden: message === null }, message ?? "");
    const form = h(
      "form",
      { class: "login", novalidate: true },
      h("label", { for: "admin-token" }, "Admin token"),
      h(
        "p",
        { class: "hint", id: "admin-token-hint" },
        "Printed by `interject serve` and kept in var/admin_token. It is kept in this tab only.",
      ),
      h("div", { class: "inline" }, input, h("button", { type: "submit", class: "primary" }, "Sign in")),
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const token = input.value.trim();
      if (!token) {
        alert.textContent = "Please enter the admin token.";
        alert.hidden = false;
        input.focus();
        return;
      }
      this.token = token;
      void this.refresh(true);
    });
    const heading = h("h1", { tabindex: -1 }, "Researcher dashboard");
    this.root.replaceChildren(h("section", { class: "page admin-login" }, heading, alert, form));
    input.focus();
  }

  private signOut(): void {
    this.closeViewer();
    this.token = null;
    saveAdminToken(null);
    this.showLogin(null);
  }

  private stopTimer(): void {
    if (this.timer !== null) window.clearTimeout(this.timer);
    this.timer = null;
  }

  private async load(): Promise<Loaded> {
    const studies = await call(this.api.GET("/api/v1/admin/studies"));
    if (this.selected === null || !studies.some((study) => study.slug === this.selected)) {
      this.selected = studies[0]?.slug ?? null;
    }
    if (this.dictionary === null) this.dictionary = await call(this.api.GET("/api/v1/admin/data-dictionary"));
    if (this.selected === null) return { studies, detail: null, participants: [], summary: null, drives: [] };
    const path = { params: { path: { slug: this.selected } } };
    const [detail, participants, summary, drives] = await Promise.all([
      call(this.api.GET("/api/v1/admin/studies/{slug}", path)),
      call(this.api.GET("/api/v1/admin/studies/{slug}/participants", path)),
      call(this.api.GET("/api/v1/admin/studies/{slug}/summary", path)),
      call(this.api.GET("/api/v1/admin/studies/{slug}/episodes", path)),
    ]);
    return { studies, detail, participants, summary, drives };
  }

  /** Load everything and redraw; the first load after signing in also checks the token. */
  async refresh(first = false): Promise<void> {
    this.stopTimer();
    try {
      const loaded = await this.load();
      if (first && this.token) saveAdminToken(this.token);
      this.render(loaded, first);
    } catch (error) {
      if (error instanceof ApiError && error.status === 401) {
        this.token = null;
        saveAdminToken(null);
        this.showLogin("That admin token was not accepted.");
        return;
      }
      const message = error instanceof ApiError ? error.detail : "The dashboard could not be loaded.";
      if (first) this.root.replaceChildren(h("section", { class: "page" }, h("h1", {}, "Researcher dashboard")));
      this.showAlert(message);
    }
    this.timer = window.setTimeout(() => void this.autoRefresh(), REFRESH_MS);
  }

  /** The periodic refresh waits while someone types into a field (a redraw would take their input). */
  private async autoRefresh(): Promise<void> {
    const active = document.activeElement;
    if (active instanceof HTMLInputElement || active instanceof HTMLTextAreaElement) {
      this.timer = window.setTimeout(() => void this.autoRefresh(), REFRESH_MS);
      return;
    }
    await this.refresh();
  }

  private showAlert(message: string | null): void {
    if (!this.alert.isConnected) {
      this.alert = h("div", { class: "alert", role: "alert" });
      this.root.querySelector("section")?.prepend(this.alert);
    }
    this.alert.hidden = message === null;
    this.alert.textContent = message ?? "";
  }

  private render(loaded: Loaded, first: boolean): void {
    const focusedId = document.activeElement instanceof HTMLElement ? document.activeElement.id : "";
    const refresh = h("button", { type: "button", class: "secondary", id: "refresh" }, "Refresh");
    refresh.addEventListener("click", () => void this.refresh());
    const signOut = h("button", { type: "button", class: "secondary", id: "sign-out" }, "Sign out");
    signOut.addEventListener("click", () => this.signOut());
    this.status = h("p", { class: "updated", role: "status" }, `Updated ${new Date().toLocaleTimeString()}.`);
    this.alert = h("div", { class: "alert", role: "alert", hidden: true });
    const heading = h("h1", { tabindex: -1 }, "Researcher dashboard");
    this.root.replaceChildren(
      h(
        "section",
        { class: "page admin" },
        h("div", { class: "admin-bar" }, heading, h("div", { class: "inline" }, this.status, refresh, signOut)),
        this.alert,
        this.viewer?.element ?? null,
        this.studies(loaded.studies),
        ...(loaded.detail ? this.study(loaded) : [h("p", {}, "No study is registered on this server yet.")]),
      ),
    );
    if (first) heading.focus({ preventScroll: true });
    else if (focusedId) document.getElementById(focusedId)?.focus({ preventScroll: true });
  }

  private studies(studies: Study[]): HTMLElement {
    const rows = studies.map((study) => {
      const show = h(
        "button",
        { type: "button", class: "secondary", id: `show-${study.slug}`, "aria-pressed": String(study.slug === this.selected) },
        study.slug === this.selected ? "Shown" : "Show",
      );
      show.addEventListener("click", () => {
        this.selected = study.slug;
        void this.refresh();
      });
      return [study.title, h("code", {}, study.slug), study.is_open ? "open" : "closed", countsText(study.participants), show];
    });
    return section("Studies", "studies-heading", table("Studies on this server", ["Study", "Slug", "Entry", "Participants", ""], rows));
  }

  private study({ detail, participants, summary, drives }: Loaded): HTMLElement[] {
    if (!detail || !summary) return [];
    const now = Date.now();
    const live = participants.filter((participant) => isLive(participant, now));
    const toggle = h("button", { type: "button", class: "secondary", id: "toggle-open" }, detail.is_open ? "Close to new participants" : "Open to new participants");
    toggle.addEventListener("click", () => void this.setOpen(detail.slug, !detail.is_open));
    const facts: [string, Child][] = [
      ["Protocol sha256", h("code", {}, detail.protocol_sha256.slice(0, 16))],
      ["Entry", detail.is_open ? "open" : "closed"],
      ["Counterbalancing", detail.counterbalancing],
      ["Participants", countsText(detail.participants)],
      ["Pilot participants", countsText(detail.pilots)],
      ["Live now", String(detail.live_participants)],
      ["Drives running", String(detail.running_episodes)],
      ["Completion rate", summary.completion_rate === null ? "—" : `${Math.round(summary.completion_rate * 100)}%`],
      ["Median time to complete", summary.median_duration_min === null ? "—" : `${numberText(summary.median_duration_min, 1)} min`],
      ["Attention check", countsText(summary.attention_check)],
    ];
    return [
      section(
        detail.title,
        "study-heading",
        h("dl", { class: "facts" }, ...facts.flatMap(([term, value]) => [h("dt", {}, term), h("dd", {}, value)])),
        h("div", { class: "actions" }, toggle),
      ),
      section(
        "Live sessions",
        "live-heading",
        table(
          "Participants active in the last two minutes",
          ["Participant", "External id", "Where", "Page", "Last seen"],
          live.map((p) => [h("code", {}, p.participant_id), p.external_id, describePage(p.current_page_id), `${p.page_index + 1} of ${p.pages_total}`, timeText(p.last_seen_at)]),
          "nobody is taking part right now.",
        ),
      ),
      section(
        "Condition orders",
        "orders-heading",
        table(
          "Completions and drop-outs per condition order",
          ["Order", "Conditions", "Completed", "Active", "Dropped", "Declined", "Screened out"],
          detail.orders.map((order) => [String(order.order_index + 1), order.conditions.join(" → "), order.completed, order.active, order.dropped, order.declined, order.screened_out]),
        ),
      ),
      section(
        "Conditions",
        "conditions-heading",
        table(
          "Conditions, questions asked and progress",
          ["Condition", "Method", "Parameters", "Questions asked", "Blocks rated", "Drives"],
          detail.conditions.map((condition) => {
            const progress = detail.condition_progress.find((entry) => entry.condition_id === condition.id);
            const parameters = Object.entries(condition.parameters).map(([name, value]) => `${name} = ${value}`);
            parameters.push(`β = ${condition.beta}`, `repeats: ${condition.repeat_rule}`);
            return [
              condition.id,
              condition.method,
              parameters.join(", "),
              String(summary.queries_per_condition[condition.id] ?? 0),
              String(progress?.blocks_rated ?? 0),
              countsText(progress?.episodes ?? {}),
            ];
          }),
        ),
        table(
          "Mean Likert ratings (± standard error)",
          ["Condition", "Item", "n", "Mean", "SE"],
          summary.likert.map((row) => [row.condition_id, row.item_id, row.n, numberText(row.mean), numberText(row.se)]),
          "no block has been rated yet.",
        ),
      ),
      section(
        "Participants",
        "participants-heading",
        this.participantTable("Every participant, drop-outs included (pilots below)", participants.filter((p) => !p.is_pilot)),
      ),
      section(
        "Pilot participants",
        "pilots-heading",
        h("p", {}, "Entered through pilot links: never counted in the condition orders, left out of interject report unless it runs with --include-pilots."),
        this.participantTable("Pilot participants", participants.filter((p) => p.is_pilot), "no pilot has entered."),
      ),
      this.drivesSection(detail.slug, drives),
      this.downloads(detail.slug),
      this.links(detail.slug),
      this.dictionarySection(),
    ];
  }

  private closeViewer(): void {
    this.viewer?.stop();
    this.viewer?.element.remove();
    this.viewer = null;
  }

  private openViewer(viewer: ReplayPlayer | LiveWatch): void {
    this.closeViewer();
    this.viewer = viewer;
    this.root.querySelector(".admin-bar")?.after(viewer.element);
    viewer.element.scrollIntoView?.({ block: "start" });
    if (viewer instanceof ReplayPlayer) void viewer.load();
    else viewer.open();
  }

  private drivesSection(slug: string, drives: Drive[]): HTMLElement {
    const rows = drives.map((drive) => {
      const replay = h("button", { type: "button", class: "secondary", "aria-label": `Replay drive ${drive.episode_id}` }, "Replay");
      replay.addEventListener("click", () => this.openViewer(new ReplayPlayer(this.api, slug, drive.episode_id, () => this.closeViewer())));
      const actions = h("div", { class: "inline" }, replay);
      if (drive.status === "running" || drive.running_on !== null) {
        const watch = h("button", { type: "button", class: "secondary", "aria-label": `Watch drive ${drive.episode_id} live` }, "Watch live");
        watch.addEventListener("click", () => this.openViewer(new LiveWatch(this.token ?? "", drive.episode_id, () => this.closeViewer())));
        actions.append(watch);
      }
      const where = drive.running_on === "this_instance" ? "running here" : drive.running_on === "other_instance" ? "running on another server instance" : drive.status;
      const who = drive.is_pilot ? `${drive.participant_id} (pilot)` : drive.is_synthetic ? `${drive.participant_id} (bot)` : drive.participant_id;
      return [h("code", {}, drive.episode_id), h("code", {}, who), describePage(drive.page_id), drive.condition_id, where, `${drive.answered} of ${drive.questions}`, timeText(drive.started_at), actions];
    });
    return section(
      "Drives",
      "drives-heading",
      h("p", {}, "Replay re-simulates a stored drive exactly (the frames the participant saw) with its questions on a timeline; a running drive can be watched live, read-only."),
      table("Every started drive", ["Drive", "Participant", "Page", "Condition", "Where", "Answered", "Started", ""], rows, "no drive has started yet."),
    );
  }

  private participantTable(caption: string, participants: Participant[], empty?: string): HTMLElement {
    return table(
      caption,
      ["Participant", "Entry", "External id", "Status", "Order", "Where", "Entries", "Attention check", "Connection check", "Entered", "Last seen"],
      participants.map((p) => [
        h("code", {}, p.participant_id),
        p.is_synthetic ? h("strong", { class: "synthetic" }, entryText(p.entry_kind, true)) : p.entry_kind,
        p.external_id,
        h("span", { class: `status status-${p.status}` }, p.status),
        `${p.order_index + 1}: ${p.condition_order.join(" → ")}`,
        `${describePage(p.current_page_id)} (${p.page_index + 1} of ${p.pages_total})`,
        p.entry_count,
        p.attention_check_passed === null ? "—" : p.attention_check_passed ? "passed" : "failed",
        screeningText(p),
        timeText(p.entered_at),
        timeText(p.last_seen_at),
      ]),
      empty,
    );
  }

  private async setOpen(slug: string, isOpen: boolean): Promise<void> {
    try {
      await call(this.api.PATCH("/api/v1/admin/studies/{slug}", { params: { path: { slug } }, body: { is_open: isOpen } }));
      await this.refresh();
    } catch (error) {
      this.showAlert(error instanceof ApiError ? error.detail : "The study could not be changed.");
    }
  }

  private async download(slug: string, what: ExportTable | "bundle" | "dictionary", format: "csv" | "parquet" = "csv"): Promise<void> {
    try {
      if (what === "bundle") {
        const blob = await call(this.api.GET("/api/v1/admin/studies/{slug}/export.zip", { params: { path: { slug } }, parseAs: "blob" }));
        save(blob, `${slug}-export.zip`);
      } else if (what === "dictionary") {
        const dictionary = await call(this.api.GET("/api/v1/admin/data-dictionary"));
        save(new Blob([JSON.stringify(dictionary, null, 2)], { type: "application/json" }), "data-dictionary.json");
      } else {
        const blob = await call(
          this.api.GET("/api/v1/admin/studies/{slug}/export/{table}", {
            params: { path: { slug, table: what }, query: { format } },
            parseAs: "blob",
          }),
        );
        save(blob, `${slug}-${what}.${format}`);
      }
      this.status.textContent = "Download started.";
    } catch (error) {
      this.showAlert(error instanceof ApiError ? error.detail : "The download failed.");
    }
  }

  private downloads(slug: string): HTMLElement {
    const button = (label: string, id: string, run: () => Promise<void>, name: string) => {
      const element = h("button", { type: "button", class: "secondary", id, "aria-label": name }, label);
      element.addEventListener("click", () => void run());
      return element;
    };
    const descriptions = new Map(this.dictionary?.tables.map((entry) => [entry.name, entry.description]) ?? []);
    const rows = EXPORT_TABLES.map((name) => [
      h("code", {}, name),
      descriptions.get(name) ?? "",
      h(
        "div",
        { class: "inline" },
        button("CSV", `download-${name}-csv`, () => this.download(slug, name, "csv"), `Download ${name} as CSV`),
        button("Parquet", `download-${name}-parquet`, () => this.download(slug, name, "parquet"), `Download ${name} as Parquet`),
      ),
    ]);
    return section(
      "Downloads",
      "downloads-heading",
      h(
        "div",
        { class: "actions" },
        button("Everything (zip)", "download-bundle", () => this.download(slug, "bundle"), "Download every table, the data dictionary and the protocol as one zip"),
        button("Data dictionary (JSON)", "download-dictionary", () => this.download(slug, "dictionary"), "Download the data dictionary as JSON"),
      ),
      table("Exported tables (every row stamped with the protocol's sha256)", ["Table", "What it holds", "Download"], rows),
    );
  }

  private links(slug: string): HTMLElement {
    const { count, note, pilot } = linkFields(this.linkDraft);
    const form = h(
      "form",
      { class: "links-form", novalidate: true },
      h("div", { class: "field" }, h("label", { for: "link-count" }, "How many links"), count),
      h("div", { class: "field" }, h("label", { for: "link-note" }, "Note (optional, stored with the links)"), note),
      h("div", { class: "field" }, h("label", { for: "link-pilot" }, pilot, " Pilot links (for trying the study: never counted, left out of the analysis)")),
      h("button", { type: "submit", class: "secondary", id: "create-links" }, "Create one-time links"),
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const n = Number(count.value);
      if (!Number.isInteger(n) || n < 1 || n > 500) {
        this.showAlert("Enter a number of links from 1 to 500.");
        count.focus();
        return;
      }
      void (async () => {
        try {
          const body = await call(
            this.api.POST("/api/v1/admin/studies/{slug}/links", {
              params: { path: { slug } },
              // links for people or pilots; synthetic links (simulated participants) come from `interject bots`
              body: { count: n, synthetic: false, pilot: pilot.checked, ...(note.value.trim() ? { note: note.value.trim() } : {}) },
            }),
          );
          this.newLinks = body.links;
          this.linkDraft = emptyLinkDraft();
          await this.refresh();
        } catch (error) {
          this.showAlert(error instanceof ApiError ? error.detail : "The links could not be created.");
        }
      })();
    });
    const created =
      this.newLinks.length > 0
        ? h(
            "div",
            { class: "new-links" },
            h("p", {}, "Copy these now: the server keeps only their hashes and cannot show them again."),
            h("ul", {}, ...this.newLinks.map((link) => h("li", {}, h("code", {}, link.url)))),
          )
        : null;
    return section("One-time links", "links-heading", form, created);
  }

  private dictionarySection(): HTMLElement {
    const tables = this.dictionary?.tables ?? [];
    const open = new Set(
      [...this.root.querySelectorAll<HTMLDetailsElement>("details[data-table]")]
        .filter((details) => details.open)
        .map((details) => details.dataset.table),
    );
    return section(
      "Data dictionary",
      "dictionary-heading",
      ...tables.map((entry) =>
        h(
          "details",
          { "data-table": entry.name, open: open.has(entry.name) },
          h("summary", {}, h("code", {}, entry.name), ` — ${entry.description}`),
          table(`Columns of ${entry.name}`, ["Column", "Type", "Description"], entry.columns.map((column) => [h("code", {}, column.name), column.type, column.description])),
        ),
      ),
    );
  }
}

export function startDashboard(root: HTMLElement): Dashboard {
  const dashboard = new Dashboard(root);
  dashboard.begin();
  return dashboard;
}
