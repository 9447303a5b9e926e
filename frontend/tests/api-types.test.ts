// @vitest-environment node
// The committed types must be what openapi-typescript makes of the committed schemas: the OpenAPI document
// (which a Python test keeps equal to the server's) and the episode WebSocket's JSON Schema (which the
// server's tests keep equal to backend/server/ws/messages.py). Regenerate both with `npm run api`.
import { readFile } from "node:fs/promises";
import { expect, it } from "vitest";
import { STREAM_TYPES, TYPES, generateStreamTypes, generateTypes } from "../scripts/api-types.mjs";

it("src/api/schema.d.ts is generated from src/api/openapi.json", async () => {
  const committed = await readFile(TYPES, "utf-8");
  expect(committed === (await generateTypes()), "stale src/api/schema.d.ts: run `npm run api`").toBe(true);
});

it("src/drive/messages.d.ts is generated from backend/server/ws/stream.schema.json", async () => {
  const committed = await readFile(STREAM_TYPES, "utf-8");
  expect(committed === (await generateStreamTypes()), "stale src/drive/messages.d.ts: run `npm run api`").toBe(true);
});
