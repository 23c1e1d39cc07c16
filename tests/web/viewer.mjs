// Drives the browser viewer in Debian's Chromium (playwright-core with
// executablePath) against a running server. Browser-side checks fail here;
// what the server saw is checked by the Rust test that runs this script
// (tests/e2e/web.rs), from the JSON line printed at the end.
//
// env: TWILL_HTTP (http://HOST:PORT), TWILL_EDITOR, TWILL_VIEWER, TWILL_SIZE
// (demo fabric side), TWILL_SHOTS (where to write the screenshots),
// CHROMIUM (default /usr/bin/chromium).
import { launch, open as openPage } from "./browser.mjs";
import assert from "node:assert/strict";
import path from "node:path";

const base = process.env.TWILL_HTTP;
const size = Number(process.env.TWILL_SIZE ?? 24);
const shots = process.env.TWILL_SHOTS ?? ".";
const browser = await launch();
const failures = [];

const open = (token, name) => openPage(browser, base, token, name, failures);
const hook = (page, fn, arg) => page.evaluate(fn, arg);
const waitFor = (page, fn, arg) => page.waitForFunction(fn, arg, { timeout: 15000 });

/** Waits for the activity log of `page` to have a line starting `text` (of class `cls`). */
const logHas = (page, text, cls) =>
  waitFor(page, ([text, cls]) => [...document.querySelectorAll(`#log li${cls ? "." + cls : ""}`)].some((li) => li.textContent.startsWith(text)), [text, cls]);
const acks = (page) => hook(page, () => window.twill.acks);
/** Runs `act`, then waits for one more Ack than before. */
async function acked(page, act) {
  const n = await acks(page);
  await act();
  await waitFor(page, (n) => window.twill.acks > n, n);
}
/** A slider set as a user leaves it: the value, then its change event. */
const slide = (page, id, value) =>
  page.$eval(`#${id}`, (e, v) => {
    e.value = String(v);
    e.dispatchEvent(new Event("change"));
  }, value);
const peopleHave = (page, names) =>
  waitFor(page, (names) => {
    const listed = [...document.querySelectorAll("#people li")].map((li) => li.textContent);
    return names.every((n) => listed.includes(n));
  }, names);
const cell = (page, s, t) => page.$eval(`#draft div[data-s="${s}"][data-t="${t}"]`, (e) => e.title);

/** Who is connected; the preset select. Returns the new fabric. */
async function peopleAndPreset(a, b) {
  // People: each page lists everyone connected (the Rust test's watcher
  // too), itself marked.
  await peopleHave(a, ["designer (you) · editor", "bob · editor", "watcher · editor"]);
  await peopleHave(b, ["bob (you) · editor", "designer · editor"]);

  // Preset: the fabric is replaced by a denim one of the same size and place.
  const old = await hook(a, () => window.twill.fabric());
  await a.selectOption("#preset", "denim-twill");
  await waitFor(a, (id) => {
    const f = window.twill.fabric();
    return f && f.id !== id && f.preset === "denim-twill" && window.twill.screenOf(0, 0) !== null;
  }, old.id);
  const fabric = await hook(a, () => window.twill.fabric());
  assert.equal(fabric.pins, old.pins, "the new fabric is pinned along its top edge as the old one was");
  await logHas(a, `✓ remove fabric ${old.id}`, "ok");
  await logHas(a, "✓ new denim-twill fabric", "ok");
  await waitFor(b, (id) => window.twill.fabric()?.id === id && window.twill.screenOf(0, 0) !== null, fabric.id);
  await logHas(b, "designer: createFabric", "ev");
  return fabric;
}

/** The wind sliders; pause, step and resume. */
async function windAndTime(a, b) {
  // Wind: speed, direction and gusts, each slider its own command.
  for (const [id, v] of [["wind-speed", 0.5], ["wind-dir", 90], ["wind-gust", 0.2]]) await acked(a, () => slide(a, id, v));
  assert.equal(await a.textContent("#wind-speed-out"), "0.5");
  assert.equal(await a.textContent("#wind-dir-out"), "90");
  assert.equal(await a.textContent("#wind-gust-out"), "0.20");
  await logHas(a, "✓ wind 0.5 m/s", "ok");
  await logHas(b, "designer: setWind", "ev");

  // Time: paused, the tick stays; a step is one tick; resumed, it runs.
  await acked(a, () => a.click("#pause"));
  await a.waitForTimeout(300);
  const paused = BigInt(await hook(a, () => window.twill.lastTick));
  await a.waitForTimeout(500);
  assert.equal(BigInt(await hook(a, () => window.twill.lastTick)), paused, "paused, the tick stays");
  await acked(a, () => a.click("#step"));
  await waitFor(a, (t) => window.twill.lastTick === t, String(paused + 1n));
  await a.waitForTimeout(300);
  assert.equal(BigInt(await hook(a, () => window.twill.lastTick)), paused + 1n, "a step is one tick");
  await acked(a, () => a.click("#resume"));
  await waitFor(a, (t) => BigInt(window.twill.lastTick) > BigInt(t) + 10n, String(paused));
  for (const what of ["pause", "step", "resume"]) await logHas(a, `✓ ${what}`, "ok");
}

/** The weave select, the draft editor and a WIF upload. Returns the WIF's draft. */
async function weaveDraftAndWif(a, b) {
  // Weave: satin 5, a 5×5 repeat in the draft editor.
  await acked(a, () => a.selectOption("#weave", "satin"));
  await waitFor(a, () => window.twill.fabric().ends === 5 && document.querySelectorAll("#draft div").length === 25);
  // A click on a crossing flips it, here and in the other browser.
  const before = await cell(a, 1, 2);
  await acked(a, () => a.click(`#draft div[data-s="1"][data-t="2"]`));
  const flipped = before.endsWith("warp up") ? before.replace("warp up", "weft up") : before.replace("weft up", "warp up");
  await waitFor(a, (want) => document.querySelector(`#draft div[data-s="1"][data-t="2"]`)?.title === want, flipped);
  await waitFor(b, (want) => document.querySelector(`#draft div[data-s="1"][data-t="2"]`)?.title === want, flipped);
  await logHas(a, "✓ flip crossing (1,2)", "ok");

  // A WIF file whose counts are smaller than what it uses: read, with a
  // warning in the log; the draft editor shows its repeat (the Rust test
  // checks it against the importer's reading of the same file).
  const wif = path.resolve("../../server/sim/tests/data/wif/over-counts.wif");
  await acked(a, () => a.setInputFiles("#wif", wif));
  await logHas(a, "✓ WIF over-counts.wif", "ok");
  await logHas(a, "  ⚠ ", "warn");
  await waitFor(a, () => {
    const f = window.twill.fabric();
    return !(f.ends === 5 && f.picks === 5) && document.querySelectorAll("#draft div").length === f.ends * f.picks;
  });
  const draft = await hook(a, () => window.twill.fabric());
  return draft;
}

/** A cut stroke, then reset. Returns the row cut and both pages' torn links. */
async function cutThenReset(a, b, fabric) {
  // Cut: a stroke along the gap between two rows in the middle.
  await a.check("#tool-cut");
  const row = Math.floor(size / 2) - 1;
  // The curtain holds still while the stroke is read and drawn: running, it
  // moved under the stroke between the reading and the server's cut (a
  // fresh-clone run once cut one link of the row below instead).
  await acked(a, () => a.click("#pause"));
  await a.waitForTimeout(300);
  const stroke = await hook(
    a,
    ([row, size]) =>
      Array.from({ length: size }, (_, s) => {
        const p = window.twill.screenOf(s, row);
        const q = window.twill.screenOf(s, row + 1);
        return { x: (p.x + q.x) / 2, y: (p.y + q.y) / 2 };
      }),
    [row, size],
  );
  const first = stroke[0];
  const last = stroke[stroke.length - 1];
  const acks2 = await acks(a);
  await a.mouse.move(first.x - 25, first.y);
  await a.mouse.down();
  for (const p of stroke) await a.mouse.move(p.x, p.y, { steps: 2 });
  await a.mouse.move(last.x + 25, last.y, { steps: 2 });
  await a.mouse.up();
  await waitFor(a, (n) => window.twill.acks > n, acks2);
  await acked(a, () => a.click("#resume"));
  await waitFor(a, () => window.twill.torn() > 0);
  await waitFor(b, () => window.twill.torn() > 0);
  await waitFor(b, () => window.twill.events.includes("designer:tear"));
  const tornA = await hook(a, () => window.twill.tornLinks());
  const tornB = await hook(b, () => window.twill.tornLinks());

  // Reset: untorn on both pages, the creation pins only.
  await acked(a, () => a.click("#reset"));
  await waitFor(a, () => window.twill.torn() === 0);
  await waitFor(b, () => window.twill.torn() === 0);
  assert.equal((await hook(a, () => window.twill.fabric())).pins, fabric.pins);
  await logHas(b, "designer: reset", "ev");
  return { row, tornA, tornB };
}

/** A pin by click, then dragged. Returns the pinned point and the drag target. */
async function pinAndDrag(a, b) {
  // Pin by click, on a free point near the bottom (the page pins whatever
  // weave point is frontmost under the cursor, and says which).
  await a.check("#tool-pin");
  await a.waitForTimeout(500);
  const at = await hook(a, ([s, t]) => window.twill.screenOf(s, t), [Math.floor(size / 2), size - 4]);
  await acked(a, () => a.mouse.click(at.x, at.y));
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
    const acks1 = await acks(a);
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
  return { s: ps, t: pt, drag };
}

/** The yarn and server-LOD views of page `a`. */
async function views(a) {
  // Yarn scale: the panel mesh gives way to a line per yarn segment
  // (24² weave points: 2·24·23 segments, the grid's lines besides).
  await a.check("#tool-orbit");
  await a.waitForTimeout(300);
  const panelDrawn = await hook(a, () => window.twill.drawn());
  await a.check("#scale-yarn");
  await hook(a, () => window.twill.zoom(0.45));
  await a.waitForTimeout(700);
  const yarnDrawn = await hook(a, () => window.twill.drawn());
  assert.ok(yarnDrawn.lines >= panelDrawn.lines + 2 * size * (size - 1), `yarn lines: ${JSON.stringify({ panelDrawn, yarnDrawn })}`);
  assert.ok(yarnDrawn.triangles < panelDrawn.triangles, `no panel mesh: ${JSON.stringify({ panelDrawn, yarnDrawn })}`);
  await a.screenshot({ path: path.join(shots, "viewer-yarn.png") });

  // Server LOD: the page subscribes to geometry; tubes and fibers arrive
  // and are drawn (tube triangles and fiber lines, which the camera picks,
  // together far more than the panel's).
  await a.check("#scale-server");
  // Back out to where the patches are yarn tubes (d between 40 and 400).
  await hook(a, () => window.twill.zoom(2.0));
  const g0 = await hook(a, () => window.twill.geometryFrames);
  await waitFor(a, (n) => window.twill.geometryFrames > n + 10, g0);
  await a.waitForTimeout(800);
  const lodDrawn = await hook(a, () => window.twill.drawn());
  const primitives = (d) => d.triangles + d.lines;
  assert.ok(primitives(lodDrawn) > 10 * primitives(panelDrawn), `server geometry drawn: ${JSON.stringify({ panelDrawn, lodDrawn })}`);
  console.error(`drawn: panel ${JSON.stringify(panelDrawn)}, yarn ${JSON.stringify(yarnDrawn)}, server LOD ${JSON.stringify(lodDrawn)}`);
  await a.screenshot({ path: path.join(shots, "viewer-server-lod.png") });
}

/** A viewer's page. Returns the messages it sent after loading. */
async function readOnlyPage() {
  // A viewer: no editing controls, and clicking, dragging and stroking
  // over the fabric sends nothing at all (messages on its socket counted,
  // not acks: its subscription is all it sent).
  const v = await open(process.env.TWILL_VIEWER, "guest");
  assert.equal(await hook(v, () => window.twill.role), "viewer");
  assert.equal(await v.isVisible("#edit"), false, "the editing panel is hidden");
  assert.equal(await v.isVisible("#tool-pin"), false);
  assert.equal(await v.isVisible("#reset"), false);
  await peopleHave(v, ["guest (you) · viewer", "watcher · editor"]);
  const sentAtLoad = await hook(v, () => window.twill.sent());
  assert.equal(sentAtLoad, 1, "the viewer's page sent its subscription only");
  const vp = await hook(v, ([s, t]) => window.twill.screenOf(s, t), [2, size - 2]);
  await v.mouse.click(vp.x, vp.y);
  await v.mouse.move(vp.x - 50, vp.y);
  await v.mouse.down();
  await v.mouse.move(vp.x + 50, vp.y, { steps: 5 });
  await v.mouse.up();
  await v.keyboard.press("Delete");
  await v.waitForTimeout(500);
  const viewerSent = (await hook(v, () => window.twill.sent())) - sentAtLoad;
  assert.equal(viewerSent, 0, "the viewer sent no command");
  return viewerSent;
}

try {
  const a = await open(process.env.TWILL_EDITOR, "designer");
  const b = await open(process.env.TWILL_EDITOR, "bob");
  assert.equal(await hook(a, () => window.twill.role), "editor");

  // The fabric is drawn: most of its screen box is not background. Polled
  // (up to 10 s): under load llvmpipe can be a frame or two behind the
  // positions the box is taken from, while the curtain swings.
  let cov = null;
  for (let i = 0; i < 20 && !(cov && cov.share > 0.3); i++) {
    await a.waitForTimeout(500);
    cov = await hook(a, () => window.twill.coverage());
  }
  assert.ok(cov && cov.share > 0.3, `fabric coverage ${JSON.stringify(cov)}`);
  await a.screenshot({ path: path.join(shots, "viewer-panel.png") });

  const fabric = await peopleAndPreset(a, b);
  await windAndTime(a, b);
  const draft = await weaveDraftAndWif(a, b);
  const { row, tornA, tornB } = await cutThenReset(a, b, fabric);
  const pinned = await pinAndDrag(a, b);
  const errors = await hook(a, () => window.twill.errors);
  assert.deepEqual(errors, [], "no command was refused");
  await views(a);

  // The editors are done. Close their pages, which render in software
  // (one of them server geometry), so the viewer's page gets the CPU: on a
  // slow day its load timed out beside them.
  for (const p of [a, b]) await p.context().close();
  const viewerSent = await readOnlyPage();
  assert.deepEqual(failures, []);
  const { s, t, drag } = pinned;
  console.log(JSON.stringify({ fabric: fabric.id, pinsBefore: fabric.pins, draft: { ends: draft.ends, picks: draft.picks }, row, pinned: { s, t }, drag, tornA, tornB, viewerSent, coverage: cov.share }));
} catch (e) {
  for (const ctx of browser.contexts()) for (const p of ctx.pages()) console.error(`--- ${p.url()}\n`, await p.evaluate(() => document.getElementById("log").innerText).catch(() => "?"));
  throw e;
} finally {
  await browser.close();
}
