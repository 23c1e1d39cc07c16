// A garment in the browser viewer (FabricInfo.garment): each panel's
// outline over its own columns, the columns between panels undrawn, and
// none of the links its absent points lose drawn as tears; then coloured
// by its fit map (strain along the weft) with a legend. Prints what the
// page drew and the legend's range as one JSON line for tests/e2e/web.rs.
//
// env: TWILL_HTTP, TWILL_VIEWER, TWILL_GARMENT (its fabric id), TWILL_AT (x,y,z
// to look at), TWILL_SHOTS, CHROMIUM.
import assert from "node:assert/strict";
import path from "node:path";
import { launch, open } from "./browser.mjs";

const browser = await launch();
const failures = [];
try {
  const page = await open(browser, process.env.TWILL_HTTP, process.env.TWILL_VIEWER, "garment-viewer", failures);
  const id = Number(process.env.TWILL_GARMENT);
  await page.waitForFunction((id) => window.twill.fabrics().some((f) => f.id === id && f.triangles > 0), id, { timeout: 60000 });
  const [x, y, z] = process.env.TWILL_AT.split(",").map(Number);
  await page.evaluate(([x, y, z]) => window.twill.aim(x, y, z, 1.4), [x, y, z]);
  const frames = await page.evaluate(() => window.twill.frames);
  await page.waitForFunction((n) => window.twill.frames > n + 5, frames, { timeout: 30000 });
  const drawn = await page.evaluate((id) => window.twill.fabrics().find((f) => f.id === id), id);
  await page.screenshot({ path: path.join(process.env.TWILL_SHOTS ?? ".", "garment.png") });
  // The fit map: the page subscribes to it once a plane is picked.
  await page.selectOption("#fit-plane", "strain-weft");
  await page.waitForFunction((id) => window.twill.fit()?.colours.some((c) => c.id === id && c.colours > 20), id, { timeout: 30000 });
  const fit = await page.evaluate(() => window.twill.fit());
  const legend = await page.evaluate(() => ({
    visible: !document.getElementById("fit-legend").hidden,
    title: document.getElementById("fit-title").textContent,
    min: document.getElementById("fit-min").textContent,
    max: document.getElementById("fit-max").textContent,
  }));
  await page.screenshot({ path: path.join(process.env.TWILL_SHOTS ?? ".", "garment-fit.png") });
  assert.deepEqual(failures, []);
  console.log(JSON.stringify({ ...drawn, fit, legend }));
} finally {
  await browser.close();
}
