// The test hooks that read the page: where a weave point is on screen, how
// much of the fabric's box is drawn, how many links the page knows torn,
// what the last render drew and how many messages the page sent.

import * as THREE from "three";
import { hooks, type Page } from "./page";

export function installProbes({ s, view, firstFabric }: Page) {
  hooks.sent = () => s.stats.sent;
  hooks.fabric = () => {
    const f = firstFabric();
    if (!f) return null;
    const d = f.info.draft;
    return { id: f.info.fabricId, preset: f.info.preset, pins: f.info.pins.length, ends: d?.ends ?? 0, picks: d?.picks ?? 0 };
  };
  hooks.drawn = () => {
    const r = view.renderer.info.render;
    return { calls: r.calls, triangles: r.triangles, lines: r.lines };
  };
  hooks.torn = () => {
    const f = firstFabric();
    return f ? f.tornWeft.size + f.tornWarp.size : 0;
  };
  hooks.tornLinks = () => {
    const f = firstFabric();
    const sorted = (l: Set<number>) => [...l].sort((x, y) => x - y);
    return f ? { weft: sorted(f.tornWeft), warp: sorted(f.tornWarp) } : { weft: [], warp: [] };
  };
  hooks.zoom = (keep) => view.zoom(keep);
  hooks.aim = (x, y, z, distance) => view.aim(new THREE.Vector3(x, y, z), distance);
  hooks.bodies = () => view.drawnBodies();
  hooks.fabrics = () => view.drawnFabrics();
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
}
