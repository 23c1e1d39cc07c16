// Validate .glb files with the Khronos glTF validator; exit 1 on any error.
// Usage: node validate.mjs FILE.glb [FILE.glb ...]
import { readFileSync } from "node:fs";
import validator from "gltf-validator";

let failed = false;
for (const path of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(readFileSync(path)));
  const { numErrors, numWarnings, messages } = report.issues;
  const info = report.info ?? {};
  console.log(JSON.stringify({ path, numErrors, numWarnings, drawCallCount: info.drawCallCount, totalVertexCount: info.totalVertexCount, totalTriangleCount: info.totalTriangleCount }));
  for (const m of messages.filter((m) => m.severity === 0)) console.log(`  error ${m.code}: ${m.message} at ${m.pointer}`);
  if (numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
