// The participant flow against a fake server transport: what it sends for each page, and how it handles
// the server's answers (new state, 401, 409, 422, no connection).
import { afterEach, beforeEach, describe, expect, it } from "vitest";
import { createApi } from "../src/api/client";
import type { DriveContext, DriveMount } from "../src/drive/boundary";
import { ParticipantFlow } from "../src/participant/flow";
import { loadEntry, saveEntry } from "../src/storage";
import { BASE, type Handler, PAGES, type Sent, fakeServer, json, stateAt } from "./fixtures";

const settle = () => new Promise((resolve) => setTimeout(resolve, 0));

function setup(handler: Handler, mountDrive?: DriveMount) {
  const server = fakeServer(handler);
  const root = document.createElement("main");
  document.body.replaceChildren(root);
  let flow: ParticipantFlow;
  const api = createApi({ baseUrl: BASE, token: () => flow.token, fetch: server.fetch });
  const redirects: string[] = [];
  const forgotten: number[] = [];
  flow = new ParticipantFlow(root, "demo", {
    api,
    mountDrive,
    redirect: (url) => redirects.push(url),
    forgetCode: () => forgotten.push(1),
  });
  return { flow, root, sent: server.sent, redirects, forgotten };
}

const heading = (root: HTMLElement) => root.querySelector("h1")?.textContent;
const button = (root: HTMLElement, name: string) =>
  [...root.querySelectorAll("button")].find((element) => element.textContent === name);
const routes = (sent: Sent[]) => sent.filter((s) => !s.path.endsWith("/events")).map((s) => `${s.method} ${s.path}`);

beforeEach(() => sessionStorage.clear());
afterEach(() => document.body.replaceChildren());

describe("entering and resuming", () => {
  it("enters with Prolific's parameters and keeps the token for this study", async () => {
    const { flow, root, sent } = setup(() => json(200, { token: "tok-1", resumed: false, state: stateAt(0) }));
    await flow.begin("?PROLIFIC_PID=pid1&STUDY_ID=st&SESSION_ID=se");
    expect(sent[0]).toMatchObject({
      method: "POST",
      path: "/api/v1/studies/demo/entries",
      body: { prolific_pid: "pid1", study_id: "st", session_id: "se" },
    });
    expect(loadEntry("demo")).toEqual({ token: "tok-1", entryKey: "prolific:pid1:st:se" });
    expect(heading(root)).toBe("Consent");
    expect(root.querySelector("[role=progressbar]")?.getAttribute("aria-valuetext")).toBe("Step 1 of 7 (0% done)");
  });

  it("resumes on the current page with the stored token after a reload", async () => {
    saveEntry("demo", { token: "tok-1", entryKey: "prolific:pid1:st:se" });
    const { flow, root, sent } = setup(() => json(200, stateAt(4)));
    await flow.begin("?PROLIFIC_PID=pid1&STUDY_ID=st&SESSION_ID=se");
    expect(routes(sent)).toEqual(["GET /api/v1/participant/state"]);
    expect(sent[0]?.authorization).toBe("Bearer tok-1");
    expect(heading(root)).toBe("About this car: Car A");
  });

  it("enters anew when the link names someone else, or when the stored token is refused", async () => {
    saveEntry("demo", { token: "old", entryKey: "prolific:other:st:se" });
    const first = setup(() => json(200, { token: "tok-2", resumed: true, state: stateAt(1) }));
    await first.flow.begin("?PROLIFIC_PID=pid1&STUDY_ID=st&SESSION_ID=se");
    expect(routes(first.sent)).toEqual(["POST /api/v1/studies/demo/entries"]);

    saveEntry("demo", { token: "replaced", entryKey: "code:abcdefgh" });
    const second = setup(({ path }) =>
      path === "/api/v1/participant/state"
        ? json(401, { error: "not_authenticated", detail: "unknown token" })
        : json(200, { token: "tok-3", resumed: true, state: stateAt(1) }),
    );
    await second.flow.begin("?code=abcdefgh");
    expect(routes(second.sent)).toEqual(["GET /api/v1/participant/state", "POST /api/v1/studies/demo/entries"]);
    expect(second.sent[1]?.body).toEqual({ link_code: "abcdefgh" });
    expect(loadEntry("demo")?.token).toBe("tok-3");
    expect(heading(second.root)).toBe("What you will do");
  });

  it("proves a held session with resume_token, and takes a link's code out of the URL once entered", async () => {
    saveEntry("demo", { token: "held", entryKey: "prolific:pid1:st:old-session" });
    const prolific = setup(() => json(200, { token: "tok-4", resumed: true, state: stateAt(1) }));
    await prolific.flow.begin("?PROLIFIC_PID=pid1&STUDY_ID=st&SESSION_ID=new-session");
    expect(prolific.sent[0]?.body).toEqual({
      prolific_pid: "pid1",
      study_id: "st",
      session_id: "new-session",
      resume_token: "held",
    });
    expect(prolific.forgotten).toEqual([]);

    sessionStorage.clear();
    const link = setup(() => json(200, { token: "tok-5", resumed: false, state: stateAt(0) }));
    await link.flow.begin("", "#code=abcdefgh");
    expect(link.sent[0]?.body).toEqual({ link_code: "abcdefgh" });
    expect(link.forgotten).toEqual([1]);
    expect(loadEntry("demo")).toEqual({ token: "tok-5", entryKey: "code:abcdefgh" });
  });

  it("shows why a re-entry is refused while the session is open elsewhere", async () => {
    const detail = "this study is open in another window or browser: please continue there.";
    const { flow, root } = setup(() => json(409, { error: "session_active", detail }));
    await flow.begin("?PROLIFIC_PID=pid1&STUDY_ID=st&SESSION_ID=se");
    expect(root.querySelector("[role=alert]")?.textContent).toContain("open in another window");
  });

  it("offers Start on an anonymous study's bare link", async () => {
    const { flow, root, sent } = setup(({ method }) =>
      method === "GET"
        ? json(200, { slug: "demo", title: "Interject demo", is_open: true, entry: { prolific: true, links: true, anonymous: true } })
        : json(200, { token: "anon", resumed: false, state: stateAt(0) }),
    );
    await flow.begin("");
    expect(heading(root)).toBe("Interject demo");
    button(root, "Start")?.click();
    await settle();
    expect(sent[1]).toMatchObject({ method: "POST", path: "/api/v1/studies/demo/entries", body: {} });
    expect(heading(root)).toBe("Consent");
  });

  it("says so when the server cannot be reached, and tries again on request", async () => {
    let online = false;
    const { flow, root } = setup(() => (online ? json(200, { token: "t", resumed: false, state: stateAt(0) }) : Promise.reject(new TypeError("offline"))));
    await flow.begin("?code=abcdefgh");
    expect(root.querySelector("[role=alert]")?.textContent).toContain("could not be reached");
    online = true;
    button(root, "Try again")?.click();
    await settle();
    await settle();
    expect(heading(root)).toBe("Consent");
  });
});

describe("pages", () => {
  async function at(index: number, handler: Handler, mountDrive?: DriveMount) {
    saveEntry("demo", { token: "tok", entryKey: "anonymous" });
    let first = true;
    const context = setup((sent) => {
      if (first && sent.path === "/api/v1/participant/state") {
        first = false;
        return json(200, stateAt(index));
      }
      return handler(sent);
    }, mountDrive);
    await context.flow.begin("");
    return context;
  }

  it("sends consent with the time the page was open and shows the next page", async () => {
    const { root, sent } = await at(0, () => json(200, stateAt(1)));
    button(root, "I agree to take part")?.click();
    await settle();
    const consent = sent.find((s) => s.path === "/api/v1/participant/consent");
    expect(consent?.body).toMatchObject({ agree: true });
    expect(typeof (consent?.body as { page_time_ms: number }).page_time_ms).toBe("number");
    expect(heading(root)).toBe("What you will do");
    expect(root.querySelector(".query-picture [role=img]")?.getAttribute("aria-label")).toContain("Change to the left lane");
  });

  it("shows the declined message after declining", async () => {
    const { root } = await at(0, () => json(200, stateAt(0, { status: "declined", declined_message: "You chose not to take part." })));
    button(root, "I do not agree")?.click();
    await settle();
    expect(root.querySelector(".declined")?.textContent).toBe("You chose not to take part.");
  });

  it("acknowledges instructions by page id", async () => {
    const { root, sent } = await at(1, () => json(200, stateAt(2)));
    button(root, "Continue")?.click();
    await settle();
    expect(routes(sent)).toContain("POST /api/v1/participant/pages/instructions-1/ack");
    expect(heading(root)).toBe("About you and your driving preferences");
  });

  it("shows where the participant is when the server says the page is no longer current (409)", async () => {
    const { root } = await at(1, ({ path }) =>
      path.endsWith("/ack") ? json(409, { error: "page_not_current", detail: "instructions-1 is done" }) : json(200, stateAt(4)),
    );
    button(root, "Continue")?.click();
    await settle();
    await settle();
    expect(heading(root)).toBe("About this car: Car A");
    expect(root.querySelector("[role=alert]")?.textContent).toContain("instructions-1 is done");
  });

  it("marks the items the server refused (422) and keeps the answers on the page", async () => {
    const { root } = await at(5, () =>
      json(422, {
        error: "invalid_answers",
        detail: "invalid answers: answers.comments: at most 20 characters are accepted",
        problems: [{ location: "answers.comments", message: "at most 20 characters are accepted", type: "invalid_answer" }],
      }),
    );
    root.querySelector("textarea")!.value = "short";
    button(root, "Continue")?.click();
    await settle();
    expect(root.querySelector('[data-item="comments"] .field-error')?.textContent).toBe("at most 20 characters are accepted");
    expect(root.querySelector("textarea")?.value).toBe("short");
    expect(root.querySelector(".alert")?.textContent).toContain("invalid answers");
  });

  it("tells the participant when another window took over (401)", async () => {
    const { root } = await at(1, () => json(401, { error: "not_authenticated", detail: "replaced" }));
    button(root, "Continue")?.click();
    await settle();
    expect(heading(root)).toBe("This session has ended");
    expect(loadEntry("demo")).toBeNull();
  });

  it("shows the completion code on the debrief", async () => {
    const { root } = await at(PAGES.length - 1, () => json(500, {}));
    expect(root.querySelector("[data-testid=completion-code]")?.textContent).toBe("DEMO");
    expect(root.querySelector("[role=progressbar]")?.getAttribute("aria-valuenow")).toBe("100");
  });

  it("redirects at the end when the study has a redirect and no code", async () => {
    saveEntry("demo", { token: "tok", entryKey: "anonymous" });
    const done = stateAt(PAGES.length - 1, {
      completion: { message: "Thanks", code: null, redirect_url: "https://app.prolific.test/submissions/complete?cc=X" },
    });
    const { flow, redirects, root } = setup(() => json(200, done));
    await flow.begin("");
    expect(redirects).toEqual(["https://app.prolific.test/submissions/complete?cc=X"]);
    expect(root.querySelector("a.button")?.getAttribute("href")).toBe("https://app.prolific.test/submissions/complete?cc=X");
  });

  it("mounts the drive view on an episode page and moves on when the drive ends", async () => {
    const contexts: DriveContext[] = [];
    let started = 0;
    let destroyed = 0;
    const mount: DriveMount = (context) => {
      contexts.push(context);
      return {
        element: document.createElement("div"),
        resumable: Promise.resolve(false),
        start: () => (started += 1),
        destroy: () => (destroyed += 1),
      };
    };
    const { root, sent } = await at(3, () => json(200, stateAt(4)), mount);
    expect(contexts[0]?.page.episode_id).toBe("0123456789abcdef01234567");
    expect(contexts[0]?.token).toBe("tok");
    expect(heading(root)).toBe("Car A: drive 1 of 1");
    expect(root.querySelector(".episode-facts")?.textContent).toBe("Drive 1 of 1 with Car A: 20 seconds.");
    expect(started).toBe(0);
    contexts[0]?.hooks.ended();
    await settle();
    expect(routes(sent).at(-1)).toBe("GET /api/v1/participant/state");
    expect(destroyed).toBe(1);
    expect(heading(root)).toBe("About this car: Car A");
  });
});
