// Test data in the server's shapes (typed by the generated schema, so a changed API breaks these too), and
// a fake transport: a function from Request to Response that records what the client sent.
import type { Page, ParticipantState, SurveyPage } from "../src/api/types";

export const BASE = "http://interject.test";

export const PRE_SURVEY: SurveyPage = {
  kind: "survey",
  id: "pre-survey",
  title: "About you and your driving preferences",
  intro: "",
  block_label: null,
  items: [
    {
      kind: "choice",
      id: "gender",
      text: "Gender",
      required: true,
      options: [
        { value: "female", label: "Female" },
        { value: "male", label: "Male" },
        { value: "non_binary", label: "Non-binary" },
        { value: "undisclosed", label: "Prefer not to say" },
      ],
    },
    {
      kind: "choice",
      id: "preferred_lane",
      text: "Which lane do you prefer?",
      required: true,
      options: [
        { value: "0", label: "Leftmost lane" },
        { value: "1", label: "Second lane from the left" },
        { value: "2", label: "Second lane from the right" },
        { value: "3", label: "Rightmost lane" },
      ],
    },
    {
      kind: "number",
      id: "preferred_speed_m_s",
      text: "What speed do you prefer to drive at?",
      required: true,
      min: 20,
      max: 30,
      integer: false,
      unit: "m/s",
    },
    {
      kind: "choice",
      id: "priority",
      text: "Which matters more to you?",
      required: true,
      options: [
        { value: "lane", label: "Staying in my preferred lane" },
        { value: "speed", label: "Driving at my preferred speed" },
      ],
    },
  ],
};

const LIKERT_TEXTS: [string, string][] = [
  ["important_points", "The car asked questions at the important decision points."],
  ["reasonable_options", "The questions included choices between reasonable options."],
  ["intelligent_questions", "Overall, the questions seemed intelligently timed and picked."],
  ["adapted_well", "Over time, the car adapted to my driving preferences."],
  ["drove_well", "Overall, the car drove in the way I wanted."],
];

export const BLOCK_SURVEY: SurveyPage = {
  kind: "survey",
  id: "block-1-survey",
  title: "About this car: Car A",
  intro: "How much do you agree with each statement about the car you just rode with?",
  block_label: "Car A",
  items: LIKERT_TEXTS.map(([id, text]) => ({
    kind: "likert" as const,
    id,
    text,
    required: true,
    points: 7,
    min_label: "Strongly disagree",
    max_label: "Strongly agree",
  })),
};

export const FINAL_SURVEY: SurveyPage = {
  kind: "survey",
  id: "final-survey",
  title: "Last questions",
  intro: "",
  block_label: null,
  items: [{ kind: "text", id: "comments", text: "Anything else?", required: false, max_length: 20 }],
};

export const PAGES: Page[] = [
  {
    kind: "consent",
    id: "consent",
    title: "Consent",
    text: "Please agree.\n\nSecond paragraph.",
    agree_label: "I agree to take part",
    decline_label: "I do not agree",
  },
  { kind: "instructions", id: "instructions-1", title: "What you will do", text: "Ride along and answer." },
  PRE_SURVEY,
  {
    kind: "episode",
    id: "block-1-episode-1",
    title: "Car A: drive 1 of 1",
    text: "",
    block_label: "Car A",
    is_practice: false,
    episode_id: "0123456789abcdef01234567",
    episode_number: 1,
    episodes_in_block: 1,
    duration_s: 20,
    countdown_s: 3,
  },
  BLOCK_SURVEY,
  FINAL_SURVEY,
  { kind: "complete", id: "complete", title: "Done", message: "Thank you for taking part." },
];

export function stateAt(pageIndex: number, overrides: Partial<ParticipantState> = {}): ParticipantState {
  const page = PAGES[pageIndex];
  if (page === undefined) throw new Error(`no page ${pageIndex}`);
  return {
    participant_id: "p-0001",
    study: { slug: "demo", title: "Interject demo", is_open: true, entry: { prolific: true, links: true, anonymous: true } },
    status: page.kind === "complete" ? "completed" : "active",
    page_index: pageIndex,
    current_page_id: page.id,
    pages: PAGES,
    completion: page.kind === "complete" ? { message: "Thank you for taking part.", code: "DEMO", redirect_url: null } : null,
    declined_message: null,
    ...overrides,
  };
}

export interface Sent {
  method: string;
  path: string;
  authorization: string | null;
  body: unknown;
}

export type Handler = (sent: Sent) => Response | Promise<Response>;

export function json(status: number, body: unknown): Response {
  return new Response(JSON.stringify(body), { status, headers: { "Content-Type": "application/json" } });
}

/** A transport that answers with ``handler`` and keeps every request it was given. */
export function fakeServer(handler: Handler): { fetch: (request: Request) => Promise<Response>; sent: Sent[] } {
  const sent: Sent[] = [];
  return {
    sent,
    async fetch(request: Request) {
      const text = request.method === "GET" ? "" : await request.text();
      const entry: Sent = {
        method: request.method,
        path: new URL(request.url).pathname + new URL(request.url).search,
        authorization: request.headers.get("Authorization"),
        body: text ? JSON.parse(text) : null,
      };
      sent.push(entry);
      return handler(entry);
    },
  };
}
