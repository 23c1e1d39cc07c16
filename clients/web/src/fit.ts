// A garment's fit map drawn as a colour map with a legend: the page picks
// one of the FitFrame's five planes (strain along the warp, the weft or the
// bias, contact pressure, gap to the body), subscribes to fit maps only
// while one is picked (the server computes them per tick for those who
// ask), and colours every weave point over the plane's range in that frame.

import type { FitMap } from "./net";
import { $, hooks, type Page } from "./page";

/** The FitFrame's planes, in its order: label, unit and the factor to it. */
export const FIT_PLANES = [
  { key: "strain-warp", label: "strain along the warp", unit: "%", factor: 100 },
  { key: "strain-weft", label: "strain along the weft", unit: "%", factor: 100 },
  { key: "strain-bias", label: "strain along the bias", unit: "%", factor: 100 },
  { key: "pressure", label: "contact pressure", unit: "Pa", factor: 1 },
  { key: "gap", label: "gap to the body", unit: "mm", factor: 1000 },
] as const;

/** The colour scale's stops (viridis), low to high. */
const STOPS: [number, number, number][] = [
  [0.267, 0.005, 0.329],
  [0.231, 0.322, 0.545],
  [0.129, 0.569, 0.549],
  [0.369, 0.788, 0.384],
  [0.993, 0.906, 0.144],
];

/** The colour of `u` in 0..1 on the scale. */
export function scaleColour(u: number): [number, number, number] {
  const x = Math.min(1, Math.max(0, Number.isFinite(u) ? u : 0)) * (STOPS.length - 1);
  const k = Math.min(STOPS.length - 2, Math.floor(x));
  const f = x - k;
  const [a, b] = [STOPS[k], STOPS[k + 1]];
  return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
}

const css = (c: number[]) => `rgb(${c.map((v) => Math.round(255 * v)).join(",")})`;

export function installFit({ s, view }: Page) {
  const legend = $("fit-legend");
  $("fit-bar").style.background = `linear-gradient(to right, ${STOPS.map(css).join(", ")})`;
  let shown: { plane: number; min: number; max: number; tick: string } | null = null;
  const showLegend = (fit: FitMap | null) => {
    const k = view.fitPlane;
    legend.hidden = k === null;
    if (k === null || !fit) return;
    const p = FIT_PLANES[k];
    const fmt = (v: number) => (v * p.factor).toFixed(p.unit === "Pa" ? 0 : p.unit === "mm" ? 1 : 2);
    $("fit-title").textContent = `${p.label} (${p.unit})`;
    $("fit-min").textContent = fmt(fit.min[k]);
    $("fit-max").textContent = fmt(fit.max[k]);
    shown = { plane: k, min: fit.min[k], max: fit.max[k], tick: fit.tick.toString() };
  };
  s.handlers.fit = (f) => {
    view.updateFit(f);
    showLegend(f.fit);
  };
  $("fit-plane").addEventListener("change", async (e) => {
    const v = (e.target as HTMLSelectElement).value;
    const k = FIT_PLANES.findIndex((p) => p.key === v);
    view.setFit(k < 0 ? null : k);
    shown = null;
    showLegend(null);
    // Fit maps are streamed with particle frames, not server geometry.
    if (view.scale !== "server") await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 60, fitMap: k >= 0 } });
  });
  hooks.fit = () => (shown ? { ...shown, colours: view.fitColours() } : null);
}
