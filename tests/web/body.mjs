// A placed body in the browser viewer: a viewer page fetches its mesh
// (GET …/bodies/{name}, GLB) and draws it shaded where its collider puts
// it; once drawn at rest it says so (a file at TWILL_SIGNAL), the test
// poses the body, and the page draws the pose (GET …/colliders/{id}/pose);
// a second page opened then draws the pose it joined late to. Prints what
// the pages drew as one JSON line for tests/e2e/web.rs.
//
// env: TWILL_HTTP, TWILL_VIEWER, TWILL_SHOTS, TWILL_SIGNAL, CHROMIUM.
import assert from "node:assert/strict";
import fs from "node:fs";
import path from "node:path";
import { launch, open } from "./browser.mjs";

const shots = process.env.TWILL_SHOTS ?? ".";
const browser = await launch();
const failures = [];
const posedShown = () => window.twill.bodies().some((b) => b.pose !== 0 && b.shown === b.pose);
try {
  const page = await open(browser, process.env.TWILL_HTTP, process.env.TWILL_VIEWER, "body-viewer", failures);
  await page.waitForFunction(() => window.twill.bodies().length > 0, null, { timeout: 60000 });
  const bodies = await page.evaluate(() => window.twill.bodies());
  // Back off so the whole body is in view, then let a few frames render.
  await page.evaluate(() => window.twill.zoom(3));
  const frames = await page.evaluate(() => window.twill.frames);
  await page.waitForFunction((n) => window.twill.frames > n + 10, frames, { timeout: 30000 });
  const drawn = await page.evaluate(() => window.twill.drawn());
  await page.screenshot({ path: path.join(shots, "body.png") });
  fs.writeFileSync(process.env.TWILL_SIGNAL, "drawn at rest\n");
  await page.waitForFunction(posedShown, null, { timeout: 90000 });
  const posed = await page.evaluate(() => window.twill.bodies());
  await page.screenshot({ path: path.join(shots, "body-posed.png") });
  const late = await open(browser, process.env.TWILL_HTTP, process.env.TWILL_VIEWER, "late-viewer", failures);
  await late.waitForFunction(posedShown, null, { timeout: 60000 });
  const joined = await late.evaluate(() => window.twill.bodies());
  assert.deepEqual(failures, []);
  console.log(JSON.stringify({ bodies, drawn, posed, joined }));
} finally {
  await browser.close();
}
