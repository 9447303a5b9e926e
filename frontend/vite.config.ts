/// <reference types="vitest/config" />
// The build is static files (frontend/dist) that the study server serves itself: index.html for /s/<slug>
// and /admin, hashed files under /assets/. Nothing is fetched from elsewhere at run time.
import { defineConfig } from "vite";

export default defineConfig({
  build: {
    outDir: "dist",
    emptyOutDir: true,
    assetsDir: "assets",
    target: "es2022",
    sourcemap: false,
    assetsInlineLimit: 0,
  },
  server: {
    // `npm run dev` beside `interject serve` on its default port.
    proxy: { "/api": "http://127.0.0.1:8000" },
  },
  test: {
    environment: "jsdom",
    include: ["tests/**/*.test.ts"],
  },
});
