// A panel cut to an outline in the browser viewer: only its intact cells
// drawn, and of its severed links only the real tear (not the links of
// points outside the outline). Prints what the page drew as one JSON line
// for tests/e2e/web.rs.
//
// env: TWILL_HTTP, TWILL_VIEWER, TWILL_PANEL (its fabric id), TWILL_SHOTS, CHROMIUM.
import assert from "node:assert/strict";
import path from "node:path";
import { launch, open } from "./browser.mjs";

const browser = await launch();
const failures = [];
try {
  const page = await open(browser, process.env.TWILL_HTTP, process.env.TWILL_VIEWER, "panel-viewer", failures);
  const id = Number(process.env.TWILL_PANEL);
  await page.waitForFunction((id) => window.twill.fabrics().some((f) => f.id === id && f.triangles > 0 && f.tears > 0), id, { timeout: 60000 });
  // Back off so the panel beside the demo curtain is in view too.
  await page.evaluate(() => window.twill.zoom(2.2));
  const frames = await page.evaluate(() => window.twill.frames);
  await page.waitForFunction((n) => window.twill.frames > n + 10, frames, { timeout: 30000 });
  const drawn = await page.evaluate((id) => window.twill.fabrics().find((f) => f.id === id), id);
  await page.screenshot({ path: path.join(process.env.TWILL_SHOTS ?? ".", "panel.png") });
  assert.deepEqual(failures, []);
  console.log(JSON.stringify(drawn));
} finally {
  await browser.close();
}
