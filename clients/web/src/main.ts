// The twill browser viewer: joins a session over the protobuf WebSocket API,
// draws its fabrics, and turns clicks, drags and strokes into commands.
// Every command's Ack or Error shows in the activity log.

import * as THREE from "three";
import {
  Edge,
  PlacementKind,
  Refused,
  Session,
  WeaveKind,
  Role,
  StreamKind,
  type Command,
  type Event,
  type FabricState,
} from "./net";
import { View, type Scale } from "./view";

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const params = new URLSearchParams(location.search);
const token = params.get("token") ?? "";
const sessionName = params.get("session") ?? "demo";
const name = params.get("name") ?? `guest-${Math.floor(Math.random() * 9000 + 1000)}`;

const log = (text: string, cls: "ok" | "err" | "ev" | "" = "") => {
  const li = document.createElement("li");
  li.textContent = text;
  if (cls) li.className = cls;
  const ol = $("log");
  ol.prepend(li);
  while (ol.children.length > 200) ol.lastChild?.remove();
};

/** Test hooks: what the page has seen (read by the Playwright tests). */
const hooks = {
  frames: 0,
  acks: 0,
  errors: [] as string[],
  events: [] as string[],
  lastTick: "0",
  role: "",
  lastDrag: null as null | { pinId: number; x: number; y: number; z: number },
  lastPinned: null as null | { s: number; t: number },
  /** Client coordinates of weave point (s, t) of the first fabric. */
  screenOf: (_s: number, _t: number): { x: number; y: number } | null => null,
  /** The first fabric's box on screen and the share of its pixels that are not background. */
  coverage: (): { box: number[]; share: number } | null => null,
  /** Torn links of the first fabric, as this page knows them. */
  torn: (): number => 0,
  setScale: (_s: Scale) => {},
  zoom: (_keep: number) => {},
};
(window as unknown as { twill: typeof hooks }).twill = hooks;

async function main() {
  if (!token) {
    $("session-label").textContent = "no token: open the URL the server printed (…/?token=…)";
    return;
  }
  const view = new View($("view") as HTMLCanvasElement);
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/v1/sessions/${encodeURIComponent(sessionName)}/ws?token=${encodeURIComponent(token)}&name=${encodeURIComponent(name)}`;
  let s: Session;
  try {
    s = await Session.connect(url, {});
  } catch (e) {
    $("session-label").textContent = `could not join: ${(e as Error).message}`;
    return;
  }
  const editor = s.welcome.role === Role.EDITOR;
  document.body.classList.toggle("viewer", !editor);
  document.body.dataset.role = editor ? "editor" : "viewer";
  $("session-label").textContent = `session ${s.welcome.session} · ${s.welcome.tickRateHz} Hz · you are ${name}`;
  $("role-label").textContent = editor ? "editor" : "viewer (read only)";

  const send = async (what: string, command: Command) => {
    if (!editor) {
      log(`${what}: viewers cannot edit`, "err");
      return null;
    }
    try {
      const ack = await s.request(command);
      hooks.acks++;
      log(`✓ ${what} · tick ${ack.tick} · ${s.stats.latencyMs.toFixed(0)} ms`, "ok");
      return ack;
    } catch (e) {
      const msg = e instanceof Refused ? e.message : String(e);
      hooks.errors.push(msg);
      log(`✗ ${what}: ${msg}`, "err");
      return null;
    }
  };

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
  const firstFabric = (): FabricState | undefined => s.fabrics.values().next().value;

  const draftEditor = () => {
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
  };

  s.handlers.frame = (f) => {
    hooks.frames++;
    hooks.lastTick = f.frame?.tick.toString() ?? "0";
    view.update(f);
  };
  s.handlers.fabrics = () => {
    view.sync(s.fabrics);
    draftEditor();
  };
  s.handlers.clients = people;
  s.handlers.event = (e: Event) => {
    const who = e.clientName || `client ${e.clientId}`;
    let what = "";
    if (e.what.case === "command") what = e.what.value.command.case ?? "command";
    else if (e.what.case === "joined") what = "joined";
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
  draftEditor();
  hooks.role = editor ? "editor" : "viewer";
  hooks.torn = () => {
    const f = firstFabric();
    return f ? f.tornWeft.size + f.tornWarp.size : 0;
  };
  hooks.zoom = (keep) => view.zoom(keep);
  hooks.screenOf = (ps, pt) => {
    const f = firstFabric();
    if (!f?.positions) return null;
    const i = pt * f.info.warpCount + ps;
    const n = f.info.warpCount * f.info.weftCount;
    const p = f.positions;
    const two = f.info.particlesPerPoint === 2;
    const v = new THREE.Vector3(...[0, 1, 2].map((a) => (two ? 0.5 * (p[3 * i + a] + p[3 * (n + i) + a]) : p[3 * i + a])));
    v.project(view.camera);
    const r = (view.renderer.domElement as HTMLCanvasElement).getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  };
  hooks.coverage = () => {
    const f = firstFabric();
    if (!f?.positions) return null;
    let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
    for (let t = 0; t < f.info.weftCount; t++) {
      for (let c = 0; c < f.info.warpCount; c++) {
        const q = hooks.screenOf(c, t);
        if (!q) continue;
        [x0, y0, x1, y1] = [Math.min(x0, q.x), Math.min(y0, q.y), Math.max(x1, q.x), Math.max(y1, q.y)];
      }
    }
    const gl = view.renderer.domElement as HTMLCanvasElement;
    const k = gl.width / gl.getBoundingClientRect().width;
    const c2 = document.createElement("canvas");
    [c2.width, c2.height] = [gl.width, gl.height];
    const g = c2.getContext("2d")!;
    g.drawImage(gl, 0, 0);
    const w = Math.max(1, Math.round((x1 - x0) * k));
    const h = Math.max(1, Math.round((y1 - y0) * k));
    const px = g.getImageData(Math.round(x0 * k), Math.round(y0 * k), w, h).data;
    let hit = 0;
    const near = (i: number, c: number[], d: number) => Math.abs(px[i] - c[0]) < d && Math.abs(px[i + 1] - c[1]) < d && Math.abs(px[i + 2] - c[2]) < d;
    for (let i = 0; i < px.length; i += 4) {
      if (!near(i, [0x1d, 0x20, 0x26], 24) && !near(i, [0x5a, 0x62, 0x70], 14) && !near(i, [0x35, 0x3a, 0x44], 14)) hit++;
    }
    return { box: [x0, y0, x1, y1], share: hit / (px.length / 4) };
  };
  await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 60 } });

  // Stats overlay, once a second.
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

  // View scale. "server": the server tessellates by level of detail from
  // this page's camera (a GEOMETRY subscription); the others draw particles.
  s.handlers.geometry = (id, g) => {
    hooks.frames++;
    view.updateGeometry(id, g);
  };
  let lastCamera = 0;
  const sendCamera = () => {
    const now = performance.now();
    if (view.scale !== "server" || now - lastCamera < 200) return;
    lastCamera = now;
    const e = view.camera.position;
    const t = view.controls.target;
    void s.request({ case: "camera", value: { eye: { x: e.x, y: e.y, z: e.z }, target: { x: t.x, y: t.y, z: t.z }, fovYRad: (view.camera.fov * Math.PI) / 180 } }).catch(() => {});
  };
  view.controls.addEventListener("change", sendCamera);
  const setScale = async (scale: Scale) => {
    const was = view.scale;
    view.setScale(scale);
    if (scale === "server" && was !== "server") {
      lastCamera = 0;
      sendCamera();
      await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 30, kind: StreamKind.GEOMETRY, geometry: { vertexBudget: 400000 } } });
    } else if (scale !== "server" && was === "server") {
      await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 60 } });
    }
  };
  hooks.setScale = (sc) => void setScale(sc);
  for (const id of ["scale-panel", "scale-yarn", "scale-server"]) $(id).addEventListener("change", (e) => void setScale((e.target as HTMLInputElement).value as Scale));

  if (!editor) return;

  // Tools: orbit, pin/drag, cut.
  let tool = "orbit";
  for (const id of ["tool-orbit", "tool-pin", "tool-cut"]) {
    $(id).addEventListener("change", (e) => {
      tool = (e.target as HTMLInputElement).value;
      view.controls.enabled = tool === "orbit";
    });
  }
  const canvas = $("view") as HTMLCanvasElement;
  const stroke = $("stroke") as HTMLCanvasElement;
  const ctx = stroke.getContext("2d")!;
  let down: { x: number; y: number } | null = null;
  let drag: { fabricId: number; pinId: number; at: THREE.Vector3; lastSent: number } | null = null;
  let path: { x: number; y: number }[] = [];
  canvas.addEventListener("pointerdown", (ev) => {
    if (tool === "orbit") return;
    down = { x: ev.clientX, y: ev.clientY };
    canvas.setPointerCapture(ev.pointerId);
    if (tool === "pin") {
      const p = view.pickPin(ev);
      if (p) drag = { ...p, lastSent: 0 };
    } else if (tool === "cut") {
      path = [{ x: ev.clientX, y: ev.clientY }];
      stroke.width = innerWidth;
      stroke.height = innerHeight;
    }
  });
  canvas.addEventListener("pointermove", (ev) => {
    if (!down) return;
    if (drag) {
      const now = performance.now();
      if (now - drag.lastSent < 33) return; // ~30 moves a second
      const to = view.onViewPlane(ev, drag.at);
      if (!to) return;
      drag.lastSent = now;
      drag.at = to;
      hooks.lastDrag = { pinId: drag.pinId, x: to.x, y: to.y, z: to.z };
      void s.request({ case: "movePin", value: { fabricId: drag.fabricId, pinId: drag.pinId, target: { x: to.x, y: to.y, z: to.z } } }).catch((e) => log(`✗ drag: ${e.message}`, "err"));
    } else if (tool === "cut") {
      path.push({ x: ev.clientX, y: ev.clientY });
      ctx.clearRect(0, 0, stroke.width, stroke.height);
      ctx.strokeStyle = "#ff5050";
      ctx.lineWidth = 2;
      ctx.beginPath();
      path.forEach((p, i) => (i ? ctx.lineTo(p.x, p.y) : ctx.moveTo(p.x, p.y)));
      ctx.stroke();
    }
  });
  canvas.addEventListener("pointerup", async (ev) => {
    if (!down) return;
    const moved = Math.hypot(ev.clientX - down.x, ev.clientY - down.y);
    down = null;
    if (drag) {
      const to = view.onViewPlane(ev, drag.at);
      if (to) hooks.lastDrag = { pinId: drag.pinId, x: to.x, y: to.y, z: to.z };
      if (to) await send(`drag pin ${drag.pinId}`, { case: "movePin", value: { fabricId: drag.fabricId, pinId: drag.pinId, target: { x: to.x, y: to.y, z: to.z } } });
      drag = null;
      return;
    }
    if (tool === "pin" && moved < 5) {
      const hit = view.pickPoint(ev);
      if (hit && (await send(`pin (${hit.s},${hit.t})`, { case: "pin", value: { fabricId: hit.fabricId, s: hit.s, t: hit.t } }))) hooks.lastPinned = { s: hit.s, t: hit.t };
      else log("pin: click on the fabric", "err");
    } else if (tool === "cut") {
      path.push({ x: ev.clientX, y: ev.clientY });
      ctx.clearRect(0, 0, stroke.width, stroke.height);
      const centre = view.fabricCentre();
      const pts = path.map((p) => view.onViewPlane({ clientX: p.x, clientY: p.y }, centre)).filter((p): p is THREE.Vector3 => p !== null);
      const dir = view.viewDirection();
      const f = firstFabric();
      if (f && pts.length >= 2) {
        await send(`cut (${pts.length} points)`, { case: "tear", value: { fabricId: f.info.fabricId, how: { case: "cut", value: { points: pts.map((p) => ({ x: p.x, y: p.y, z: p.z })), direction: { x: dir.x, y: dir.y, z: dir.z } } } } });
      }
      path = [];
    }
  });

  // Wind.
  const wind = () => {
    const speed = Number(($("wind-speed") as HTMLInputElement).value);
    const dir = (Number(($("wind-dir") as HTMLInputElement).value) * Math.PI) / 180;
    const gust = Number(($("wind-gust") as HTMLInputElement).value);
    $("wind-speed-out").textContent = speed.toFixed(1);
    $("wind-dir-out").textContent = ($("wind-dir") as HTMLInputElement).value;
    $("wind-gust-out").textContent = gust.toFixed(2);
    // "From" 0° blows along +z (from behind the viewer's default side).
    void send(`wind ${speed.toFixed(1)} m/s`, {
      case: "setWind",
      value: { wind: { velocity: { x: Math.sin(dir) * speed, y: 0, z: Math.cos(dir) * speed }, gustAmplitude: gust, gustFrequencyHz: 0.4, turbulence: 0.3, turbulenceScaleM: 0.2 } },
    });
  };
  for (const id of ["wind-speed", "wind-dir", "wind-gust"]) $(id).addEventListener("change", wind);

  // Weave, preset, WIF.
  $("weave").addEventListener("change", async (e) => {
    const v = (e.target as HTMLSelectElement).value;
    const f = firstFabric();
    if (!v || !f) return;
    const weave =
      v === "plain" ? { kind: WeaveKind.PLAIN } : v === "twill" ? { kind: WeaveKind.TWILL, over: 3, under: 1 } : v === "satin" ? { kind: WeaveKind.SATIN, shafts: 5 } : { kind: WeaveKind.BASKET, basketSize: 2 };
    await send(`weave ${v}`, { case: "editWeave", value: { fabricId: f.info.fabricId, edit: { case: "weave", value: weave } } });
  });
  $("preset").addEventListener("change", async (e) => {
    const preset = (e.target as HTMLSelectElement).value;
    const f = firstFabric();
    if (!preset || !f) return;
    // A new fabric of the same size and place, of the chosen preset.
    const i = f.info;
    const top = i.pins.length ? i.pins.reduce((a, p) => (p.s < a.s ? p : a)) : null;
    const origin = top?.target ?? { x: -((i.warpCount - 1) * i.warpSpacingM) / 2, y: 1.5, z: 0 };
    const removed = await send(`remove fabric ${i.fabricId}`, { case: "removeFabric", value: { fabricId: i.fabricId } });
    if (!removed) return;
    s.fabrics.delete(i.fabricId);
    await send(`new ${preset} fabric`, {
      case: "createFabric",
      value: { name: `${preset} curtain`, warpCount: i.warpCount, weftCount: i.weftCount, preset, spacingM: i.warpSpacingM, placement: { kind: PlacementKind.HANGING, origin }, pinEdge: Edge.TOP },
    });
    view.sync(s.fabrics);
  });
  $("wif").addEventListener("change", async (e) => {
    const file = (e.target as HTMLInputElement).files?.[0];
    const f = firstFabric();
    if (!file || !f) return;
    await send(`WIF ${file.name}`, { case: "editWeave", value: { fabricId: f.info.fabricId, edit: { case: "weave", value: { kind: WeaveKind.WIF, wif: await file.text() } } } });
  });

  // Time.
  $("pause").onclick = () => send("pause", { case: "pause", value: {} });
  $("resume").onclick = () => send("resume", { case: "resume", value: {} });
  $("step").onclick = () => send("step", { case: "step", value: { ticks: 1 } });
  $("reset").onclick = () => send("reset", { case: "reset", value: { fabricId: 0 } });
}

void main();
