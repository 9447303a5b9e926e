// The participant's path through a study, page by page, driven by GET /participant/state: the server's
// plan says which page is current; each page's action (consent, acknowledge, survey, drive) returns the
// new state. The token lives in sessionStorage, so a reload resumes on the same page.
import { type Api, ApiError, call, createApi } from "../api/client";
import type { Answers, EpisodePage, Page, ParticipantState, StudyPublic, SurveyPage } from "../api/types";
import type { DriveMount } from "../drive/boundary";
import { liveDriveView } from "../drive/live";
import { episodePage } from "../pages/episode";
import { screenedOutPage, screeningPage } from "../pages/screening";
import { completePage, consentPage, declinedPage, instructionsPage } from "../pages/simple";
import { surveyForm } from "../pages/survey";
import { loadEntry, saveEntry } from "../storage";
import { h } from "../ui/dom";
import { progressBar } from "../ui/progress";
import { ANONYMOUS, type UrlEntry, entryFromUrl, withoutCode } from "./entry";
import { EventLog } from "./events";
import { type DeviceFacts, deviceFacts, measure } from "./screening";

const EVENT_FLUSH_MS = 10_000;
const REDIRECT_DELAY_MS = 3000;

export interface FlowOptions {
  api?: Api;
  mountDrive?: DriveMount;
  redirect?: (url: string) => void;
  /** Called once entered: takes a link code out of the address bar and the history. */
  forgetCode?: () => void;
  /** The viewport and pointer the connection check reports (this browser's by default). */
  device?: () => DeviceFacts;
}

function replaceUrlWithoutCode(): void {
  const clean = withoutCode(window.location.href);
  if (clean !== window.location.href) window.history.replaceState(window.history.state, "", clean);
}

export class ParticipantFlow {
  token: string | null = null;
  private entryKey: string | null = null;
  private state: ParticipantState | null = null;
  private shownAt = 0;
  private teardown: (() => void)[] = [];
  private readonly api: Api;
  private readonly mountDrive: DriveMount;
  private readonly redirect: (url: string) => void;
  private readonly forgetCode: () => void;
  private readonly device: () => DeviceFacts;
  readonly events: EventLog;
  private alert: HTMLElement = h("div");

  constructor(
    private readonly root: HTMLElement,
    private readonly slug: string,
    options: FlowOptions = {},
  ) {
    this.api = options.api ?? createApi({ baseUrl: window.location.origin, token: () => this.token });
    this.mountDrive = options.mountDrive ?? ((context) => liveDriveView(context));
    this.redirect =
      options.redirect ?? ((url) => window.setTimeout(() => window.location.assign(url), REDIRECT_DELAY_MS));
    this.forgetCode = options.forgetCode ?? replaceUrlWithoutCode;
    this.device = options.device ?? deviceFacts;
    this.events = new EventLog((events) =>
      this.token ? call(this.api.POST("/api/v1/participant/events", { body: { events } })) : Promise.reject(),
    );
  }

  /** Resume with the stored token, enter from the URL, or show how to enter. */
  async begin(search: string, hash = ""): Promise<void> {
    this.showMessage("Loading…", "Loading the study.");
    const fromUrl = entryFromUrl(search, hash);
    const stored = loadEntry(this.slug);
    try {
      if (stored && (fromUrl === null || fromUrl.key === stored.entryKey)) {
        this.token = stored.token;
        this.entryKey = stored.entryKey;
        try {
          this.show(await call(this.api.GET("/api/v1/participant/state")));
          return;
        } catch (error) {
          if (!(error instanceof ApiError && error.status === 401)) throw error;
          this.forget();
        }
      }
      if (fromUrl) {
        await this.enter(fromUrl);
        return;
      }
      const study = await call(this.api.GET("/api/v1/studies/{slug}", { params: { path: { slug: this.slug } } }));
      this.showLanding(study, stored !== null);
    } catch (error) {
      this.showFailure(error, () => void this.begin(search, hash));
    }
  }

  private forget(): void {
    this.token = null;
    this.entryKey = null;
    saveEntry(this.slug, null);
  }

  /**
   * Enter with ``entry``. A token this tab still holds goes along as ``resume_token``: the proof that lets the
   * server hand this browser its session back at once (without it, a session open elsewhere is refused).
   */
  private async enter(entry: UrlEntry): Promise<void> {
    const held = this.token ?? loadEntry(this.slug)?.token;
    const request = held ? { ...entry.request, resume_token: held } : entry.request;
    const body = await call(
      this.api.POST("/api/v1/studies/{slug}/entries", { params: { path: { slug: this.slug } }, body: request }),
    );
    this.token = body.token;
    this.entryKey = entry.key;
    saveEntry(this.slug, { token: body.token, entryKey: entry.key });
    if (entry.request.link_code) this.forgetCode();
    this.show(body.state);
  }

  private pageTime(): number {
    return Math.max(0, Math.round(performance.now() - this.shownAt));
  }

  // ---- rendering ----------------------------------------------------------------------------------------

  private clear(): void {
    for (const undo of this.teardown.splice(0)) undo();
  }

  private frame(title: string, body: HTMLElement, progress: ParticipantState | null): void {
    this.clear();
    this.alert = h("div", { class: "alert", role: "alert", hidden: true });
    const heading = h("h1", { tabindex: -1 }, title);
    this.root.replaceChildren(
      h(
        "header",
        { class: "study-header" },
        h("p", { class: "study-title" }, progress?.study.title ?? "Interject"),
        progress ? progressBar({ index: progress.page_index, total: progress.pages.length }) : null,
      ),
      h("section", { class: "page", "aria-labelledby": "page-heading" }, heading, this.alert, body),
    );
    heading.id = "page-heading";
    heading.focus({ preventScroll: true });
    document.documentElement.scrollTop = 0;
    this.shownAt = performance.now();
  }

  private showMessage(title: string, text: string): void {
    this.frame(title, h("p", {}, text), null);
  }

  /** Show a problem above the page; ``retry`` adds a button that tries again. */
  notify(message: string | null, retry?: () => void): void {
    if (message === null) {
      this.alert.hidden = true;
      this.alert.replaceChildren();
      return;
    }
    this.alert.replaceChildren(h("p", {}, message));
    if (retry) {
      const button = h("button", { type: "button", class: "secondary" }, "Try again");
      button.addEventListener("click", () => {
        this.notify(null);
        retry();
      });
      this.alert.append(button);
    }
    this.alert.hidden = false;
  }

  private showFailure(error: unknown, retry: () => void): void {
    const message = error instanceof ApiError ? error.detail : "Something went wrong while loading the study.";
    this.frame("The study could not be loaded", h("div"), null);
    this.notify(message, retry);
  }

  private showLanding(study: StudyPublic, sessionEnded: boolean): void {
    const parts: HTMLElement[] = [];
    if (sessionEnded) {
      parts.push(h("p", {}, "Your earlier session ended (the study was opened in another window or tab)."));
    }
    if (!study.is_open) {
      parts.push(h("p", {}, "This study is not taking new participants at the moment."));
    } else {
      if (study.entry.anonymous) {
        const start = h("button", { type: "button", class: "primary" }, "Start");
        start.addEventListener("click", () => void this.act(() => this.enter(ANONYMOUS)));
        parts.push(h("p", {}, "Press Start to begin."), h("div", { class: "actions" }, start));
      }
      if (study.entry.links) parts.push(this.codeForm());
      if (!study.entry.anonymous && study.entry.prolific) {
        parts.push(h("p", {}, "If you take part through Prolific, please open the study from Prolific's link."));
      }
    }
    this.frame(study.title, h("div", { class: "landing" }, ...parts), null);
  }

  private codeForm(): HTMLElement {
    const input = h("input", { id: "link-code", name: "code", autocomplete: "off", required: true, spellcheck: "false" });
    const form = h(
      "form",
      { class: "code-form", novalidate: true },
      h("label", { for: "link-code" }, "If you were given a code, enter it here"),
      h("div", { class: "inline" }, input, h("button", { type: "submit", class: "secondary" }, "Enter with code")),
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const code = input.value.trim();
      if (!code) {
        this.notify("Please enter your code.");
        input.focus();
        return;
      }
      void this.act(() => this.enter({ request: { link_code: code }, key: `code:${code}` }));
    });
    return form;
  }

  /** Show the state: the current page, or the end (declined, completed). */
  show(state: ParticipantState): void {
    this.state = state;
    if (state.status === "declined") {
      this.frame("Thank you", declinedPage(state.declined_message ?? "You chose not to take part."), state);
      return;
    }
    if (state.status === "screened_out" && state.screened_out) {
      this.frame(state.screened_out.title, screenedOutPage(state.screened_out), state);
      return;
    }
    const page = state.pages[state.page_index];
    if (page === undefined) {
      this.frame("Something is wrong", h("p", {}, "The study's plan has no current page."), state);
      return;
    }
    this.events.record("page_view", { pageId: page.id, episodeId: page.kind === "episode" ? page.episode_id : null });
    void this.events.flush();
    this.render(page, state);
  }

  private render(page: Page, state: ParticipantState): void {
    switch (page.kind) {
      case "consent":
        this.frame(
          page.title,
          consentPage(page, (agree) =>
            this.act(async () =>
              this.show(
                await call(this.api.POST("/api/v1/participant/consent", { body: { agree, page_time_ms: this.pageTime() } })),
              ),
            ),
          ),
          state,
        );
        return;
      case "instructions": {
        const first = state.pages.find((candidate) => candidate.kind === "instructions") === page;
        this.frame(
          page.title,
          instructionsPage(page, first, () =>
            this.act(async () =>
              this.show(
                await call(
                  this.api.POST("/api/v1/participant/pages/{page_id}/ack", {
                    params: { path: { page_id: page.id } },
                    body: { page_time_ms: this.pageTime() },
                  }),
                ),
              ),
            ),
          ),
          state,
        );
        return;
      }
      case "screening":
        this.frame(
          page.title,
          screeningPage(page, () =>
            this.act(async () => {
              const report = await measure(this.api, this.device());
              const body = { ...report, page_time_ms: this.pageTime() };
              this.show(await call(this.api.POST("/api/v1/participant/screening", { body })));
            }),
          ),
          state,
        );
        return;
      case "survey":
        this.renderSurvey(page, state);
        return;
      case "episode":
        this.renderEpisode(page, state);
        return;
      case "complete": {
        const completion = state.completion ?? { message: page.message, code: null, redirect_url: null };
        this.frame(page.title, completePage(completion, this.redirect), state);
        return;
      }
    }
  }

  private renderSurvey(page: SurveyPage, state: ParticipantState): void {
    const form = surveyForm(page, (answers: Answers) =>
      this.act(
        async () =>
          this.show(
            await call(
              this.api.POST("/api/v1/participant/surveys/{page_id}", {
                params: { path: { page_id: page.id } },
                body: { answers, page_time_ms: this.pageTime() },
              }),
            ),
          ),
        (error) => error.status === 422 && form.showServerProblems(error),
      ),
    );
    this.frame(page.title, form.element, state);
  }

  private renderEpisode(page: EpisodePage, state: ParticipantState): void {
    const token = this.token ?? "";
    const view = episodePage(page, this.mountDrive, {
      api: this.api,
      token,
      hooks: {
        ended: () => void this.act(async () => this.show(await call(this.api.GET("/api/v1/participant/state")))),
        notice: (message) => this.notify(message),
      },
    });
    this.frame(page.title, view.element, state);
    this.teardown.push(() => view.destroy());
  }

  // ---- actions ------------------------------------------------------------------------------------------

  /**
   * Run a page's action; show what went wrong when it fails. ``handled`` may take an error over (a survey
   * marks its fields) and still gets the general message above the page.
   */
  async act(run: () => Promise<void>, handled?: (error: ApiError) => boolean): Promise<void> {
    try {
      await run();
    } catch (error) {
      if (!(error instanceof ApiError)) {
        console.error(error);
        this.notify("Something went wrong on this page. Please reload it; your answers so far are saved.");
        return;
      }
      if (error.status === 401) {
        this.sessionLost();
        return;
      }
      if (error.status === 409) {
        await this.resync(error.detail);
        return;
      }
      handled?.(error);
      this.notify(error.detail, error.isNetwork ? () => void this.act(run, handled) : undefined);
    }
  }

  /** The server's state differs from the page's (another tab, a resend): show where the participant is. */
  private async resync(detail: string): Promise<void> {
    try {
      this.show(await call(this.api.GET("/api/v1/participant/state")));
      this.notify(`The study had already moved on (${detail}). This is where you are now.`);
    } catch (error) {
      this.notify(error instanceof ApiError ? error.detail : detail);
    }
  }

  private sessionLost(): void {
    const key = this.entryKey;
    this.forget();
    const resume = h("button", { type: "button", class: "primary" }, "Continue here");
    const again = key !== null && key !== "anonymous" ? resume : null;
    resume.addEventListener("click", () => void this.begin(window.location.search));
    this.frame(
      "This session has ended",
      h(
        "div",
        {},
        h("p", {}, "The study was opened in another window or tab, which now holds your place."),
        again
          ? h("p", {}, "To continue in this window instead, press the button (the other window then stops).")
          : null,
        again ? h("div", { class: "actions" }, again) : null,
      ),
      this.state,
    );
  }

  /** Focus, visibility and size changes while the study is open. */
  watchWindow(): void {
    const place = () => {
      const page = this.state?.pages[this.state.page_index];
      return { pageId: page?.id ?? null, episodeId: page?.kind === "episode" ? page.episode_id : null };
    };
    window.addEventListener("focus", () => this.events.record("focus", place()));
    window.addEventListener("blur", () => this.events.record("blur", place()));
    document.addEventListener("visibilitychange", () => {
      this.events.record(document.visibilityState === "hidden" ? "hidden" : "visible", place());
      if (document.visibilityState === "hidden") void this.events.flush();
    });
    let resizeTimer: number | null = null;
    window.addEventListener("resize", () => {
      if (resizeTimer !== null) window.clearTimeout(resizeTimer);
      resizeTimer = window.setTimeout(() => {
        this.events.record("resize", place(), { width: window.innerWidth, height: window.innerHeight });
      }, 500);
    });
    window.setInterval(() => void this.events.flush(), EVENT_FLUSH_MS);
  }
}

export function startParticipant(root: HTMLElement, slug: string): ParticipantFlow {
  const flow = new ParticipantFlow(root, slug);
  flow.watchWindow();
  void flow.begin(window.location.search, window.location.hash);
  return flow;
}
