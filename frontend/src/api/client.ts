// The one way the browser talks to the study server: a typed client generated from the server's OpenAPI
// document (src/api/openapi.json -> src/api/schema.d.ts, `npm run api`), with the bearer token added to
// every request and every failure turned into an ApiError carrying the server's error code and message.
import createClient, { type Client } from "openapi-fetch";
import type { components, paths } from "./schema";

export type Schemas = components["schemas"];
export type Api = Client<paths>;

/** One field's problem in a 422 answer, e.g. {location: "answers.priority", message: "an answer is required"}. */
export interface Problem {
  location: string;
  message: string;
  type: string;
}

const STATUS_TEXT: Record<number, string> = {
  400: "The request was not understood.",
  401: "Your session is no longer valid.",
  404: "Not found.",
  409: "This step does not match what the server has stored.",
  413: "The answer is too large to send.",
  422: "Some answers are not valid.",
  500: "The server had a problem. Please try again in a moment.",
};

/** A failed request: ``status`` 0 means the server could not be reached at all. */
export class ApiError extends Error {
  constructor(
    readonly status: number,
    readonly code: string,
    readonly detail: string,
    readonly problems: Problem[] = [],
  ) {
    super(detail);
    this.name = "ApiError";
  }

  get isNetwork(): boolean {
    return this.status === 0;
  }

  /** Problems keyed by the field they name after ``prefix`` (``answers.`` gives item ids). */
  problemsUnder(prefix: string): Map<string, string> {
    const found = new Map<string, string>();
    for (const problem of this.problems) {
      if (problem.location.startsWith(prefix)) found.set(problem.location.slice(prefix.length), problem.message);
    }
    return found;
  }
}

function isRecord(value: unknown): value is Record<string, unknown> {
  return typeof value === "object" && value !== null && !Array.isArray(value);
}

function toProblem(value: unknown): Problem | null {
  if (!isRecord(value)) return null;
  const { location, message, type } = value;
  if (typeof location !== "string" || typeof message !== "string") return null;
  return { location, message, type: typeof type === "string" ? type : "invalid" };
}

/** The ApiError for an error response (the server's ``{error, detail, problems}``, or anything else). */
export function errorFrom(status: number, body: unknown): ApiError {
  const fallback = STATUS_TEXT[status] ?? STATUS_TEXT[Math.floor(status / 100) * 100] ?? `Request failed (${status}).`;
  if (!isRecord(body)) return new ApiError(status, `http_${status}`, fallback);
  const code = typeof body.error === "string" ? body.error : `http_${status}`;
  const detail = typeof body.detail === "string" && body.detail.length > 0 ? body.detail : fallback;
  const problems = Array.isArray(body.problems)
    ? body.problems.map(toProblem).filter((problem): problem is Problem => problem !== null)
    : [];
  return new ApiError(status, code, detail, problems);
}

export const NETWORK_ERROR_TEXT = "The server could not be reached. Check your connection and try again.";

interface Result {
  data?: unknown;
  error?: unknown;
  response: Response;
}

/** The data of a successful call; an ApiError for an error response or an unreachable server. */
export async function call<R extends Result>(request: Promise<R>): Promise<NonNullable<R["data"]>> {
  let result: R;
  try {
    result = await request;
  } catch (cause) {
    if (cause instanceof ApiError) throw cause;
    throw new ApiError(0, "network", NETWORK_ERROR_TEXT);
  }
  if (result.error !== undefined || !result.response.ok) throw errorFrom(result.response.status, result.error);
  return result.data as NonNullable<R["data"]>;
}

export interface ApiOptions {
  /** Origin of the server; the page's own origin in the browser. */
  baseUrl: string;
  /** The bearer token to send now (read on every request, so a new token applies at once). */
  token: () => string | null;
  /** Transport (openapi-fetch hands it a Request); the browser's fetch by default, tests pass their own. */
  fetch?: (request: Request) => Promise<Response>;
}

export function createApi(options: ApiOptions): Api {
  const client = createClient<paths>({
    baseUrl: options.baseUrl,
    fetch: options.fetch ?? ((input: Request) => globalThis.fetch(input)),
  });
  client.use({
    onRequest({ request }) {
      const token = options.token();
      if (token) request.headers.set("Authorization", `Bearer ${token}`);
      return request;
    },
  });
  return client;
}
