// Decodes the frame cases of tests/e2e/decoders.rs with the viewer's own
// decoder and prints their values as JSON (one array per case).
import { readFileSync } from "node:fs";
import { decodeValues } from "../../clients/web/src/net";

interface Case {
  data: number[];
  count: number;
  plane: number;
  row: number;
  predictor: number;
}

const cases: Case[] = JSON.parse(readFileSync(process.argv[2], "utf8"));
const out: number[][] = [];
for (const c of cases) {
  out.push(Array.from(await decodeValues(Uint8Array.from(c.data), c.count, c.plane, c.row, c.predictor)));
}
console.log(JSON.stringify(out));
