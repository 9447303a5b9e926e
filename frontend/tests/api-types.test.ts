// @vitest-environment node
// The committed types must be what openapi-typescript makes of the committed OpenAPI document (which a
// Python test keeps equal to the server's): regenerate both with `npm run api`.
import { readFile } from "node:fs/promises";
import { expect, it } from "vitest";
import { TYPES, generateTypes } from "../scripts/api-types.mjs";

it("src/api/schema.d.ts is generated from src/api/openapi.json", async () => {
  const committed = await readFile(TYPES, "utf-8");
  expect(committed === (await generateTypes()), "stale src/api/schema.d.ts: run `npm run api`").toBe(true);
});
