// The twill browser viewer: joins a session over the protobuf WebSocket API,
// draws its fabrics, and turns clicks, drags and strokes into commands.
// Every command's Ack or Error shows in the activity log.
//
// The page's parts: `page.ts` (what they share, the test hooks),
// `panels.ts` (people, draft editor, events, stats), `scale.ts` (the view
// scale and the geometry stream), `tools.ts` (pin, drag, cut),
// `controls.ts` (wind, weave, preset, WIF, time), `fit.ts` (a garment's
// fit map as a colour map and legend), `probes.ts` (test probes of what is
// drawn); `net.ts` (the connection and frame decoding)
// and `view.ts` (the three.js scene).

import { installFit } from "./fit";
import { Refused, Session, Role, type Command } from "./net";
import { installControls } from "./controls";
import { $, hooks, log, type Page } from "./page";
import { installPanels, startStats } from "./panels";
import { installProbes } from "./probes";
import { installScale } from "./scale";
import { installTools } from "./tools";
import { View } from "./view";

const params = new URLSearchParams(location.search);
const token = params.get("token") ?? "";
const sessionName = params.get("session") ?? "demo";
const name = params.get("name") ?? `guest-${Math.floor(Math.random() * 9000 + 1000)}`;

(window as unknown as { twill: typeof hooks }).twill = hooks;

async function main() {
  if (!token) {
    $("session-label").textContent = "no token: open the URL the server printed (…/?token=…)";
    return;
  }
  const view = new View($("view") as HTMLCanvasElement);
  view.bodyUrl = (body) => `/v1/sessions/${encodeURIComponent(sessionName)}/bodies/${encodeURIComponent(body)}?token=${encodeURIComponent(token)}`;
  view.poseUrl = (id) => `/v1/sessions/${encodeURIComponent(sessionName)}/colliders/${id}/pose?token=${encodeURIComponent(token)}`;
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
      // What the server read leniently (a WIF file's liberties).
      for (const w of ack.warnings) log(`  ⚠ ${w}`, "warn");
      return ack;
    } catch (e) {
      const msg = e instanceof Refused ? e.message : String(e);
      hooks.errors.push(msg);
      log(`✗ ${what}: ${msg}`, "err");
      return null;
    }
  };
  const page: Page = { s, view, editor, send, firstFabric: () => s.fabrics.values().next().value };

  installPanels(page);
  hooks.role = editor ? "editor" : "viewer";
  installProbes(page);
  await s.request({ case: "subscribe", value: { fabricIds: [], rateHz: 60 } });
  startStats(page);
  installScale(page);
  installFit(page);
  if (!editor) return;
  installTools(page);
  installControls(page);
}

void main();
