// The editor's pointer tools: orbit, pin (click) and drag (a pin), cut (a
// stroke drawn over the view, sent as a cut along the view direction).

import * as THREE from "three";
import { $, hooks, log, type Page } from "./page";

export function installTools({ s, view, send, firstFabric }: Page) {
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
}
