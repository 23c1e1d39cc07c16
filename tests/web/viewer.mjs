// Drives the browser viewer in Debian's Chromium (playwright-core with
// executablePath) against a running server. Browser-side checks fail here;
// what the server saw is checked by the Rust test that runs this script
// (tests/e2e/web.rs), from the JSON line printed at the end.
//
// env: TWILL_HTTP (http://HOST:PORT), TWILL_EDITOR, TWILL_VIEWER, TWILL_SIZE
// (demo fabric side), TWILL_SHOTS (where to write the screenshots),
// CHROMIUM (default /usr/bin/chromium).
import { chromium } from "playwright-core";
import assert from "node:assert/strict";
import path from "node:path";

const base = process.env.TWILL_HTTP;
const size = Number(process.env.TWILL_SIZE ?? 24);
const shots = process.env.TWILL_SHOTS ?? ".";
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  // WebGL on the CPU: no GPU on CI machines.
  args: ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
});
const failures = [];

async function open(token, name) {
  const ctx = await browser.newContext({ viewport: { width: 1100, height: 760 } });
  const page = await ctx.newPage();
  page.on("pageerror", (e) => failures.push(`${name}: ${e.message}`));
  // Generous: on a 2-core machine each open page renders WebGL in software.
  await page.goto(`${base}/?token=${token}&name=${name}`, { timeout: 60000 });
  await page.waitForFunction(() => window.twill && window.twill.frames > 20, null, { timeout: 60000 });
  return page;
}
const hook = (page, fn, arg) => page.evaluate(fn, arg);
const waitFor = (page, fn, arg) => page.waitForFunction(fn, arg, { timeout: 15000 });

try {
  const a = await open(process.env.TWILL_EDITOR, "designer");
  const b = await open(process.env.TWILL_EDITOR, "bob");
  assert.equal(await hook(a, () => window.twill.role), "editor");

  // The fabric is drawn: most of its screen box is not background.
  await a.waitForTimeout(500);
  const cov = await hook(a, () => window.twill.coverage());
  assert.ok(cov && cov.share > 0.3, `fabric coverage ${JSON.stringify(cov)}`);
  await a.screenshot({ path: path.join(shots, "viewer-panel.png") });

  // Pin by click, on a free point near the bottom (the page pins whatever
  // weave point is frontmost under the cursor, and says which).
  await a.check("#tool-pin");
  const acks0 = await hook(a, () => window.twill.acks);
  const at = await hook(a, ([s, t]) => window.twill.screenOf(s, t), [Math.floor(size / 2), size - 4]);
  await a.mouse.click(at.x, at.y);
  await waitFor(a, (n) => window.twill.acks > n, acks0);
  const { s: ps, t: pt } = await hook(a, () => window.twill.lastPinned);
  // The other browser hears of it, naming the designer.
  await waitFor(b, () => window.twill.events.includes("designer:pin"));

  // Drag the pin: 40 px right and 30 px up.
  // Up to three gestures: on a slow day a press can land on a frame the
  // page has not drawn yet and miss the pin (what the server saw is
  // checked either way: one pin, held where the last drag left it).
  for (let attempt = 1; ; attempt++) {
    await a.waitForTimeout(300);
    const pin = await hook(a, ([s, t]) => window.twill.screenOf(s, t), [ps, pt]);
    const acks1 = await hook(a, () => window.twill.acks);
    await a.mouse.move(pin.x, pin.y);
    await a.mouse.down();
    await a.mouse.move(pin.x + 40, pin.y - 30, { steps: 10 });
    await a.mouse.up();
    try {
      await waitFor(a, (n) => window.twill.acks > n, acks1);
      break;
    } catch (e) {
      if (attempt === 3) throw e;
      console.error(`drag ${attempt} got no ack; again`);
    }
  }
  const drag = await hook(a, () => window.twill.lastDrag);
  assert.ok(drag, "a drag target was sent");
  await waitFor(b, () => window.twill.events.includes("designer:movePin"));

  // Cut: a stroke along the gap between two rows in the middle.
  await a.check("#tool-cut");
  const row = Math.floor(size / 2) - 1;
  const stroke = [];
  for (let s = 0; s < size; s++) {
    const p = await hook(a, ([s, t]) => window.twill.screenOf(s, t), [s, row]);
    const q = await hook(a, ([s, t]) => window.twill.screenOf(s, t), [s, row + 1]);
    stroke.push({ x: (p.x + q.x) / 2, y: (p.y + q.y) / 2 });
  }
  const first = stroke[0];
  const last = stroke[stroke.length - 1];
  const acks2 = await hook(a, () => window.twill.acks);
  await a.mouse.move(first.x - 25, first.y);
  await a.mouse.down();
  for (const p of stroke) await a.mouse.move(p.x, p.y, { steps: 2 });
  await a.mouse.move(last.x + 25, last.y, { steps: 2 });
  await a.mouse.up();
  await waitFor(a, (n) => window.twill.acks > n, acks2);
  await waitFor(a, () => window.twill.torn() > 0);
  await waitFor(b, () => window.twill.torn() > 0);
  await waitFor(b, () => window.twill.events.includes("designer:tear"));
  const tornA = await hook(a, () => window.twill.torn());
  const tornB = await hook(b, () => window.twill.torn());
  const errors = await hook(a, () => window.twill.errors);
  assert.deepEqual(errors, [], "no command was refused");

  // Yarn scale.
  await a.check("#tool-orbit");
  await a.check("#scale-yarn");
  await hook(a, () => window.twill.zoom(0.45));
  await a.waitForTimeout(700);
  await a.screenshot({ path: path.join(shots, "viewer-yarn.png") });

  // Server LOD: the page subscribes to geometry; tubes and fibers arrive.
  await a.check("#scale-server");
  // Back out to where the patches are yarn tubes (d between 40 and 400).
  await hook(a, () => window.twill.zoom(2.0));
  const g0 = await hook(a, () => window.twill.frames);
  await waitFor(a, (n) => window.twill.frames > n + 10, g0);
  await a.waitForTimeout(800);
  await a.screenshot({ path: path.join(shots, "viewer-server-lod.png") });

  // The editors are done. Close their pages, which render in software
  // (one of them server geometry), so the viewer's page gets the CPU: on a
  // slow day its load timed out beside them.
  for (const p of [a, b]) await p.context().close();

  // A viewer: no editing controls, and clicking the fabric sends nothing.
  const v = await open(process.env.TWILL_VIEWER, "guest");
  assert.equal(await hook(v, () => window.twill.role), "viewer");
  assert.equal(await v.isVisible("#edit"), false, "the editing panel is hidden");
  assert.equal(await v.isVisible("#tool-pin"), false);
  assert.equal(await v.isVisible("#reset"), false);
  const vp = await hook(v, ([s, t]) => window.twill.screenOf(s, t), [2, size - 2]);
  await v.mouse.click(vp.x, vp.y);
  await v.mouse.move(vp.x - 50, vp.y);
  await v.mouse.down();
  await v.mouse.move(vp.x + 50, vp.y, { steps: 5 });
  await v.mouse.up();
  await v.waitForTimeout(500);
  const viewerAcks = await hook(v, () => window.twill.acks);
  assert.equal(viewerAcks, 0, "the viewer sent no command");
  assert.deepEqual(failures, []);
  console.log(JSON.stringify({ pinned: { s: ps, t: pt }, drag, tornA, tornB, viewerAcks, coverage: cov.share }));
} catch (e) {
  for (const ctx of browser.contexts()) for (const p of ctx.pages()) console.error(`--- ${p.url()}\n`, await p.evaluate(() => document.getElementById("log").innerText).catch(() => "?"));
  throw e;
} finally {
  await browser.close();
}
