// `npm run api`: dump the server's OpenAPI document, then regenerate the TypeScript types of the HTTP API
// and of the episode WebSocket's messages.
import { execFileSync } from "node:child_process";
import { existsSync } from "node:fs";
import { writeFile } from "node:fs/promises";
import { fileURLToPath } from "node:url";
import { STREAM_TYPES, TYPES, generateStreamTypes, generateTypes } from "./api-types.mjs";

const root = fileURLToPath(new URL("../..", import.meta.url));
const venvPython = `${root}.venv/bin/python`;
const python = existsSync(venvPython) ? venvPython : "python3";
execFileSync(python, [`${root}frontend/scripts/openapi.py`], { stdio: "inherit" });
await writeFile(TYPES, await generateTypes());
console.log("wrote frontend/src/api/schema.d.ts");
await writeFile(STREAM_TYPES, await generateStreamTypes());
console.log("wrote frontend/src/drive/messages.d.ts");
