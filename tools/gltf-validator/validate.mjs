// Validate a glTF 2.0 asset (.glb or .gltf) with the Khronos glTF Validator and print its report.
//
//   node tools/gltf-validator/validate.mjs FILE.glb
//
// Prints the report as JSON on stdout (issues.numErrors / numWarnings / messages: code,
// severity 0 error, 1 warning, 2 info, 3 hint; message; pointer). Exit status: 0 without
// errors (warnings allowed: the caller decides), 1 with errors, 2 when the file cannot be read
// or the validator refuses it. External buffers and images of a .gltf are read beside it.
// Needs `npm ci --prefix tools/gltf-validator` once (the validator runs offline after that).
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file || process.argv.length > 3) {
  console.error("usage: node validate.mjs FILE.glb");
  process.exit(2);
}

let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (err) {
  console.error(`${file}: ${err.message}`);
  process.exit(2);
}

let report;
try {
  report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0, // all of them
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
} catch (err) {
  console.error(`${file}: the validator refused it: ${err}`);
  process.exit(2);
}
console.log(JSON.stringify(report, null, 2));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
