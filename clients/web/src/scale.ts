// The view scale. "server": the server tessellates by level of detail from
// this page's camera (a GEOMETRY subscription); the others draw particles.

import { StreamKind } from "./net";
import { $, hooks, type Page } from "./page";
import type { Scale } from "./view";

export function installScale({ s, view }: Page) {
  s.handlers.geometry = (id, g) => {
    hooks.frames++;
    hooks.geometryFrames++;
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
      await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 60, fitMap: view.fitPlane !== null } });
    }
  };
  hooks.setScale = (sc) => void setScale(sc);
  for (const id of ["scale-panel", "scale-yarn", "scale-server"]) $(id).addEventListener("change", (e) => void setScale((e.target as HTMLInputElement).value as Scale));
}
