// A placed body in the browser viewer: a viewer page fetches its mesh
// (GET …/bodies/{name}, GLB) and draws it shaded where its collider puts
// it. Prints what the page drew as one JSON line for tests/e2e/web.rs.
//
// env: TWILL_HTTP, TWILL_VIEWER, TWILL_SHOTS, CHROMIUM.
import assert from "node:assert/strict";
import path from "node:path";
import { launch, open } from "./browser.mjs";

const browser = await launch();
const failures = [];
try {
  const page = await open(browser, process.env.TWILL_HTTP, process.env.TWILL_VIEWER, "body-viewer", failures);
  await page.waitForFunction(() => window.twill.bodies().length > 0, null, { timeout: 60000 });
  const bodies = await page.evaluate(() => window.twill.bodies());
  // Back off so the whole body is in view, then let a few frames render.
  await page.evaluate(() => window.twill.zoom(3));
  const frames = await page.evaluate(() => window.twill.frames);
  await page.waitForFunction((n) => window.twill.frames > n + 10, frames, { timeout: 30000 });
  const drawn = await page.evaluate(() => window.twill.drawn());
  await page.screenshot({ path: path.join(process.env.TWILL_SHOTS ?? ".", "body.png") });
  assert.deepEqual(failures, []);
  console.log(JSON.stringify({ bodies, drawn }));
} finally {
  await browser.close();
}
