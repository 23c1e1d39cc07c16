// The side panels: who is connected, the draft editor, the activity log's
// events, and the stats overlay.

import { Role, type Event } from "./net";
import { $, hooks, log, type Page } from "./page";

/** Installs the session's handlers for frames, fabrics, people and events. */
export function installPanels(page: Page) {
  const { s, view } = page;
  const people = () => {
    const ul = $("people");
    ul.replaceChildren(
      ...[...s.clients.values()].map((c) => {
        const li = document.createElement("li");
        li.textContent = `${c.name || "client " + c.clientId}${c.clientId === s.welcome.clientId ? " (you)" : ""} · ${c.role === Role.EDITOR ? "editor" : "viewer"}`;
        return li;
      }),
    );
  };
  s.handlers.frame = (f) => {
    hooks.frames++;
    hooks.lastTick = f.frame?.tick.toString() ?? "0";
    view.update(f);
  };
  s.handlers.fabrics = () => {
    view.sync(s.fabrics);
    draftEditor(page);
  };
  s.handlers.clients = people;
  s.handlers.event = (e: Event) => {
    const who = e.clientName || `client ${e.clientId}`;
    let what = "";
    if (e.what.case === "command") {
      const c = e.what.value.command;
      what = c.case ?? "command";
      // A body uploaded again under its name: its mesh is fetched anew.
      if (c.case === "addBody") view.forgetBody(c.value.name);
    } else if (e.what.case === "joined") what = "joined";
    else if (e.what.case === "left") what = "left";
    hooks.events.push(`${who}:${what}`);
    log(`${who}: ${what}`, "ev");
  };
  s.handlers.closed = (why) => {
    $("session-label").textContent = `disconnected: ${why}`;
    log(`disconnected: ${why}`, "err");
  };
  view.sync(s.fabrics);
  people();
  draftEditor(page);
}

/** The first fabric's draft as a grid of crossings; a click flips one. */
function draftEditor({ send, firstFabric }: Page) {
  const f = firstFabric();
  const box = $("draft");
  const d = f?.info.draft;
  if (!f || !d || d.ends > 32 || d.picks > 32) {
    box.replaceChildren();
    return;
  }
  box.style.gridTemplateColumns = `repeat(${d.ends}, 10px)`;
  const cells: HTMLElement[] = [];
  for (let t = 0; t < d.picks; t++) {
    for (let c = 0; c < d.ends; c++) {
      const up = d.warpUp[t * d.ends + c] !== 0;
      const el = document.createElement("div");
      el.style.background = up ? "#" + (d.warpColours[c] ?? 0x2b3f7a).toString(16).padStart(6, "0") : "#" + (d.weftColours[t] ?? 0xeeeeee).toString(16).padStart(6, "0");
      el.dataset.s = String(c);
      el.dataset.t = String(t);
      el.title = `(${c},${t}) ${up ? "warp" : "weft"} up`;
      el.onclick = () =>
        send(`flip crossing (${c},${t})`, { case: "editWeave", value: { fabricId: f.info.fabricId, edit: { case: "region", value: { s0: c, t0: t, width: 1, height: 1, warpUp: new Uint8Array([up ? 0 : 1]) } } } });
      cells.push(el);
    }
  }
  box.replaceChildren(...cells);
}

/** Frames, ticks and bytes per second, and the command→ack latency, once a second. */
export function startStats({ s }: Page) {
  let last = { frames: 0, bytes: 0, tick: 0n, at: performance.now() };
  setInterval(() => {
    const now = performance.now();
    const dt = (now - last.at) / 1000;
    const st = s.stats;
    const ticks = Number(st.lastTick - last.tick) / dt;
    $("stats").textContent =
      `frames ${((st.frames - last.frames) / dt).toFixed(1)}/s   ticks ${ticks.toFixed(1)}/s   ${((st.bytes - last.bytes) / dt / 1024).toFixed(0)} KiB/s\n` +
      `tick ${st.lastTick}   command→ack ${Number.isNaN(st.latencyMs) ? "–" : st.latencyMs.toFixed(0) + " ms"}`;
    last = { frames: st.frames, bytes: st.bytes, tick: st.lastTick, at: now };
  }, 1000);
}
