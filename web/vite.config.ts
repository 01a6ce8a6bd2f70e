import { defineConfig } from "vitest/config";

// The viewer builds into the Python package, so `shiwa serve` needs no Node at run time.
export default defineConfig({
  base: "./",
  build: {
    outDir: "../src/shiwa/serve/static",
    emptyOutDir: true,
    target: "es2022",
    chunkSizeWarningLimit: 1500,
  },
  test: {
    include: ["test/**/*.test.ts"],
    environment: "node",
    // The browser tests share one `shiwa serve` and one chromium; run files one at a time.
    fileParallelism: false,
    testTimeout: 60_000,
    hookTimeout: 300_000,
  },
});
