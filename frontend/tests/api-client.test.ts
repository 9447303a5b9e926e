import { describe, expect, it } from "vitest";
import { ApiError, NETWORK_ERROR_TEXT, call, createApi, errorFrom } from "../src/api/client";
import { BASE, fakeServer, json, stateAt } from "./fixtures";

describe("errorFrom", () => {
  it("keeps the server's code, detail and per-field problems", () => {
    const error = errorFrom(422, {
      error: "invalid_answers",
      detail: "invalid answers: answers.priority: an answer is required",
      problems: [
        { location: "answers.priority", message: "an answer is required", type: "missing" },
        { location: "page_time_ms", message: "too large", type: "less_than_equal" },
        { nonsense: true },
      ],
    });
    expect(error.status).toBe(422);
    expect(error.code).toBe("invalid_answers");
    expect(error.detail).toContain("an answer is required");
    expect(error.problems).toHaveLength(2);
    expect([...error.problemsUnder("answers.")]).toEqual([["priority", "an answer is required"]]);
  });

  it("falls back to a plain message for bodies that are not the server's error shape", () => {
    expect(errorFrom(502, "<html>Bad gateway</html>").detail).toBe("The server had a problem. Please try again in a moment.");
    expect(errorFrom(409, { detail: "" }).detail).toBe("This step does not match what the server has stored.");
    expect(errorFrom(418, null).detail).toBe("The request was not understood.");
    expect(errorFrom(302, null).detail).toBe("Request failed (302).");
    expect(errorFrom(404, null).code).toBe("http_404");
  });
});

describe("createApi and call", () => {
  it("sends the current token as a bearer token and returns the typed data", async () => {
    let token: string | null = "first-token";
    const server = fakeServer(() => json(200, stateAt(0)));
    const api = createApi({ baseUrl: BASE, token: () => token, fetch: server.fetch });
    const state = await call(api.GET("/api/v1/participant/state"));
    expect(state.current_page_id).toBe("consent");
    token = "second-token";
    await call(api.GET("/api/v1/participant/state"));
    expect(server.sent.map((sent) => sent.authorization)).toEqual(["Bearer first-token", "Bearer second-token"]);
  });

  it("sends no Authorization header without a token", async () => {
    const server = fakeServer(() => json(200, { slug: "demo", title: "Demo", is_open: true, entry: { prolific: true, links: true, anonymous: true } }));
    const api = createApi({ baseUrl: BASE, token: () => null, fetch: server.fetch });
    await call(api.GET("/api/v1/studies/{slug}", { params: { path: { slug: "demo" } } }));
    expect(server.sent[0]?.authorization).toBeNull();
    expect(server.sent[0]?.path).toBe("/api/v1/studies/demo");
  });

  it("turns an error response into an ApiError", async () => {
    const server = fakeServer(() => json(409, { error: "page_not_current", detail: "page block-1-survey is not the current page" }));
    const api = createApi({ baseUrl: BASE, token: () => "t", fetch: server.fetch });
    const failure = call(
      api.POST("/api/v1/participant/pages/{page_id}/ack", { params: { path: { page_id: "instructions-1" } }, body: {} }),
    );
    await expect(failure).rejects.toBeInstanceOf(ApiError);
    await expect(failure).rejects.toMatchObject({ status: 409, code: "page_not_current" });
  });

  it("turns an unreachable server into a network ApiError", async () => {
    const api = createApi({
      baseUrl: BASE,
      token: () => "t",
      fetch: () => Promise.reject(new TypeError("Failed to fetch")),
    });
    const error = await call(api.GET("/api/v1/participant/state")).catch((caught: unknown) => caught);
    expect(error).toBeInstanceOf(ApiError);
    expect((error as ApiError).isNetwork).toBe(true);
    expect((error as ApiError).detail).toBe(NETWORK_ERROR_TEXT);
  });

  it("reads an export as a blob", async () => {
    const server = fakeServer(() => new Response("a,b\n1,2\n", { status: 200, headers: { "Content-Type": "text/csv" } }));
    const api = createApi({ baseUrl: BASE, token: () => "admin", fetch: server.fetch });
    const blob = await call(
      api.GET("/api/v1/admin/studies/{slug}/export/{table}", {
        params: { path: { slug: "demo", table: "queries" }, query: { format: "csv" } },
        parseAs: "blob",
      }),
    );
    expect(await blob.text()).toBe("a,b\n1,2\n");
    expect(server.sent[0]?.path).toBe("/api/v1/admin/studies/demo/export/queries?format=csv");
  });
});
