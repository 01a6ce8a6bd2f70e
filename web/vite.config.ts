import { readdirSync, readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import type { Plugin } from "vite";
import { defineConfig } from "vitest/config";

const here = (p: string) => fileURLToPath(new URL(p, import.meta.url));

/** MediaPipe's wasm runtime (the npm package's `wasm/` folder) copied into the build under
 * `track/wasm/`, so the "send my face" page loads it from `shiwa serve`, never from a CDN. */
function trackingRuntime(): Plugin {
  const dir = here("./node_modules/@mediapipe/tasks-vision/wasm/");
  return {
    name: "shiwa-tracking-runtime",
    apply: "build",
    generateBundle() {
      for (const name of readdirSync(dir)) {
        this.emitFile({ type: "asset", fileName: `track/wasm/${name}`, source: readFileSync(`${dir}${name}`) });
      }
    },
  };
}

// The viewer builds into the Python package, so `shiwa serve` needs no Node at run time.
export default defineConfig({
  base: "./",
  plugins: [trackingRuntime()],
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
