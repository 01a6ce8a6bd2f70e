// Validate a .glb with the Khronos glTF validator; print its JSON report on stdout.
// Usage: node validate.mjs FILE.glb
import { readFile } from "node:fs/promises";
import { basename } from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb");
  process.exit(2);
}
const bytes = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(bytes, {
  uri: basename(file),
  maxIssues: 0, // report every issue
  writeTimestamp: false,
});
process.stdout.write(JSON.stringify(report, null, 1) + "\n");
