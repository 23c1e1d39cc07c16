// The editor's controls: wind, weave, preset, WIF upload, and time
// (pause, resume, step, reset).

import { Edge, PlacementKind, WeaveKind } from "./net";
import { $, type Page } from "./page";

export function installControls({ s, view, send, firstFabric }: Page) {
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
