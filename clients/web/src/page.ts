// What every part of the page shares: the element lookup, the activity
// log, the test hooks, and the connected session with its send helper.

import type { Ack, Command, FabricState, Session } from "./net";
import type { DrawnBody, View, Scale } from "./view";

export const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;

export const log = (text: string, cls: "ok" | "err" | "ev" | "warn" | "" = "") => {
  const li = document.createElement("li");
  li.textContent = text;
  if (cls) li.className = cls;
  const ol = $("log");
  ol.prepend(li);
  while (ol.children.length > 200) ol.lastChild?.remove();
};

/** Test hooks: what the page has seen (read by the Playwright tests). */
export const hooks = {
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
  /** The first fabric: its id, preset, pin count and draft repeat. */
  fabric: (): { id: number; preset: string; pins: number; ends: number; picks: number } | null => null,
  /** Messages the page has sent on its socket. */
  sent: (): number => 0,
  /** The fit map shown: its plane, the range its legend reads, the tick, and each garment's distinct colours. */
  fit: (): null | { plane: number; min: number; max: number; tick: string; colours: { id: number; colours: number }[] } => null,
  /** Geometry frames (server LOD) the page has drawn from. */
  geometryFrames: 0,
  /** What the last render drew (three.js's counts). */
  drawn: (): { calls: number; triangles: number; lines: number } => ({ calls: 0, triangles: 0, lines: 0 }),
  /** The first fabric's torn links by index, as this page knows them. */
  tornLinks: (): { weft: number[]; warp: number[] } => ({ weft: [], warp: [] }),
  setScale: (_s: Scale) => {},
  zoom: (_keep: number) => {},
  aim: (_x: number, _y: number, _z: number, _distance: number) => {},
  /** The bodies drawn now (colliders placing them, their meshes loaded). */
  bodies: (): DrawnBody[] => [],
  /** Each fabric drawn: triangles of its panel mesh, torn links drawn. */
  fabrics: (): { id: number; triangles: number; tears: number }[] => [],
};

/** The joined session as the page's parts use it. */
export interface Page {
  s: Session;
  view: View;
  editor: boolean;
  /** Sends a command; logs its Ack or Error under `what` (null if refused). */
  send: (what: string, command: Command) => Promise<Ack | null>;
  firstFabric: () => FabricState | undefined;
}
