// Validate glTF files with the Khronos glTF validator; print one JSON object
// {"<path>": <validation report>, ...} on stdout. Exit 0 unless a file could not be read.
// Usage: node validate.mjs FILE.glb [FILE2.gltf ...]
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const reports = {};
for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  reports[file] = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 1000,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
}
process.stdout.write(JSON.stringify(reports) + "\n");
