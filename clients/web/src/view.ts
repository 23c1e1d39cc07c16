// The 3D view: three.js scene, camera, and the fabric drawn from particle
// states — a lit panel mesh through the pair midpoints (panel scale) or a
// line per yarn through its particles (yarn scale) — with torn links,
// pins, colliders (bodies as shaded meshes, fetched once as GLB from the
// server, a posed body's vertices fetched once a pose) and a ground grid.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import type { ColliderState, Draft, FabricInfo, FitMap } from "./net";
import { FabricState, GeometryState } from "./net";
import { scaleColour } from "./fit";

/** panel / yarn: drawn here from particles; server: tessellated by the server by LOD. */
export type Scale = "panel" | "yarn" | "server";

/** A fabric as the server tessellates it: triangles (panel, yarn tubes) and fiber strips. */
class GeometryDrawing {
  readonly group = new THREE.Group();
  readonly mesh = new THREE.Mesh(new THREE.BufferGeometry(), new THREE.MeshStandardMaterial({ vertexColors: true, side: THREE.DoubleSide, roughness: 0.8 }));
  readonly lines = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ vertexColors: true }));
  private topology = -1;

  constructor() {
    this.group.add(this.mesh, this.lines);
  }

  update(g: GeometryState) {
    const tv = g.triangleVertices;
    if (this.topology !== g.topology) {
      this.mesh.geometry.dispose();
      this.lines.geometry.dispose();
      const mg = new THREE.BufferGeometry();
      mg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * tv), 3));
      mg.setAttribute("normal", new THREE.BufferAttribute(new Float32Array(3 * tv), 3));
      mg.setAttribute("color", new THREE.BufferAttribute(g.colors.slice(0, 4 * tv), 4, true));
      mg.setIndex(new THREE.BufferAttribute(g.indices, 1));
      this.mesh.geometry = mg;
      const lg = new THREE.BufferGeometry();
      lg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * g.lineVertices), 3));
      lg.setAttribute("color", new THREE.BufferAttribute(g.colors.slice(4 * tv), 4, true));
      const seg: number[] = [];
      for (let k = 0; k + 1 < g.stripOffsets.length; k++) for (let i = g.stripOffsets[k]; i + 1 < g.stripOffsets[k + 1]; i++) seg.push(i, i + 1);
      lg.setIndex(seg);
      this.lines.geometry = lg;
      this.topology = g.topology;
    }
    (this.mesh.geometry.getAttribute("position").array as Float32Array).set(g.positions.subarray(0, 3 * tv));
    this.mesh.geometry.getAttribute("position").needsUpdate = true;
    (this.mesh.geometry.getAttribute("normal").array as Float32Array).set(g.normals.subarray(0, 3 * tv));
    this.mesh.geometry.getAttribute("normal").needsUpdate = true;
    this.mesh.geometry.computeBoundingSphere();
    (this.lines.geometry.getAttribute("position").array as Float32Array).set(g.positions.subarray(3 * tv));
    this.lines.geometry.getAttribute("position").needsUpdate = true;
    this.lines.geometry.computeBoundingSphere();
  }
}

function rgb(c: number): [number, number, number] {
  return [((c >> 16) & 255) / 255, ((c >> 8) & 255) / 255, (c & 255) / 255];
}

/** Colour of weave point (s, t): the yarn on top there, mixed a little
 * with the other, as a panel seen from a distance blends them (a pure
 * per-point checkerboard aliases into moiré stripes). */
function pointColour(d: Draft | undefined, s: number, t: number): [number, number, number] {
  if (!d || d.ends === 0) return [0.8, 0.8, 0.8];
  const up = d.warpUp[(t % d.picks) * d.ends + (s % d.ends)] !== 0;
  const warp = rgb(d.warpColours[s % d.ends] ?? 0x2b3f7a);
  const weft = rgb(d.weftColours[t % d.picks] ?? 0xeeeeee);
  const [top, under] = up ? [warp, weft] : [weft, warp];
  return [0, 1, 2].map((k) => 0.6 * top[k] + 0.4 * under[k]) as [number, number, number];
}

/**
 * Per weave point, 1 where it lies outside a panel's outline (`FabricInfo.outline`,
 * x, y pairs in the fabric's plane) by half a spacing or more: the server's rule
 * (`twill_sim::clip`), point by point; null without an outline.
 */
export function absentPoints(outline: number[], m: number, n: number, ls: number, lt: number): Uint8Array | null {
  if (outline.length < 6) return null;
  const k = outline.length / 2;
  const half = 0.5 * Math.min(ls, lt);
  const out = new Uint8Array(m * n);
  for (let t = 0; t < n; t++) {
    for (let s = 0; s < m; s++) {
      const [px, py] = [s * ls, t * lt];
      let inside = false;
      let near = false;
      for (let e = 0; e < k && !near; e++) {
        const [ax, ay] = [outline[2 * e], outline[2 * e + 1]];
        const f = ((e + 1) % k) * 2;
        const [bx, by] = [outline[f], outline[f + 1]];
        if (ay > py !== by > py && px < ax + ((py - ay) / (by - ay)) * (bx - ax)) inside = !inside;
        const [dx, dy] = [bx - ax, by - ay];
        const dd = dx * dx + dy * dy;
        const u = dd > 0 ? Math.min(1, Math.max(0, ((px - ax) * dx + (py - ay) * dy) / dd)) : 0;
        near = (ax + u * dx - px) ** 2 + (ay + u * dy - py) ** 2 < half * half;
      }
      if (!inside && !near) out[t * m + s] = 1;
    }
  }
  return out;
}

/**
 * A garment's absent weave points (`FabricInfo.garment`): each panel's outline
 * over its own columns by the rule of `absentPoints`, the columns between
 * panels absent; null for a fabric that is not a garment.
 */
export function garmentAbsent(info: FabricInfo): Uint8Array | null {
  const g = info.garment;
  if (!g) return null;
  const { warpCount: m, weftCount: n, warpSpacingM: ls, weftSpacingM: lt } = info;
  const out = new Uint8Array(m * n).fill(1);
  for (const p of g.panels) {
    const own = absentPoints(p.outline, p.columns, n, ls, lt);
    for (let t = 0; t < n; t++) {
      for (let s = 0; s < p.columns; s++) {
        out[t * m + p.firstColumn + s] = own ? own[t * p.columns + s] : 0;
      }
    }
  }
  return out;
}

class FabricDrawing {
  readonly group = new THREE.Group();
  readonly mesh: THREE.Mesh;
  readonly yarns: THREE.LineSegments;
  readonly tears: THREE.LineSegments;
  /** A garment's seams: a line along each through its holding stitches, and each stitch's thread. */
  readonly seams: THREE.LineSegments;
  private topology = -1;
  /** The fit-map plane the panel mesh is coloured by (null: the draft's colours). */
  fitPlane: number | null = null;
  /** The fit map and plane the colours show now (null: the draft's). */
  private coloured: { fit: FitMap; plane: number } | null = null;
  private m: number;
  private n: number;
  /** Weave points outside the panel's outline (their links are not tears); null: none. */
  private absent: Uint8Array | null;

  constructor(public fabric: FabricState) {
    const { warpCount: m, weftCount: n } = fabric.info;
    this.m = m;
    this.n = n;
    this.absent =
      garmentAbsent(fabric.info) ?? absentPoints(fabric.info.outline, m, n, fabric.info.warpSpacingM, fabric.info.weftSpacingM);
    const mid = new THREE.BufferGeometry();
    mid.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * m * n), 3));
    mid.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * m * n), 3));
    this.mesh = new THREE.Mesh(mid, new THREE.MeshStandardMaterial({ vertexColors: true, side: THREE.DoubleSide, roughness: 0.85, metalness: 0 }));
    this.mesh.name = `fabric-${fabric.info.fabricId}`;
    const ppp = fabric.info.particlesPerPoint;
    const yarn = new THREE.BufferGeometry();
    yarn.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * m * n * ppp), 3));
    yarn.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * m * n * ppp), 3));
    this.yarns = new THREE.LineSegments(yarn, new THREE.LineBasicMaterial({ vertexColors: true }));
    const tear = new THREE.BufferGeometry();
    this.tears = new THREE.LineSegments(tear, new THREE.LineBasicMaterial({ color: 0xff3030 }));
    this.seams = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xffd040 }));
    this.group.add(this.mesh, this.yarns, this.tears, this.seams);
  }

  /** Index buffers and colours: rebuilt when links tear or the draft changes. */
  private rebuildTopology() {
    const f = this.fabric;
    const { m, n } = this;
    const d = f.info.draft;
    const weftIntact = (s: number, t: number) => !f.tornWeft.has(t * (m - 1) + s);
    const warpIntact = (s: number, t: number) => !f.tornWarp.has(t * m + s);
    const tri: number[] = [];
    for (let t = 0; t + 1 < n; t++) {
      for (let s = 0; s + 1 < m; s++) {
        // A cell is drawn when its four links are intact: no triangle spans a tear.
        if (!(weftIntact(s, t) && weftIntact(s, t + 1) && warpIntact(s, t) && warpIntact(s + 1, t))) continue;
        const a = t * m + s;
        tri.push(a, a + 1, a + m, a + 1, a + m + 1, a + m);
      }
    }
    this.mesh.geometry.setIndex(tri);
    const col = this.mesh.geometry.getAttribute("color") as THREE.BufferAttribute;
    for (let t = 0; t < n; t++) for (let s = 0; s < m; s++) col.setXYZ(t * m + s, ...pointColour(d, s, t));
    col.needsUpdate = true;
    this.coloured = null;

    // Yarn lines: weft yarns through the weft particles, warp yarns through
    // the warp particles (the same particles for the single model).
    const ppp = f.info.particlesPerPoint;
    const warpBase = ppp === 2 ? m * n : 0;
    const seg: number[] = [];
    for (let t = 0; t < n; t++) for (let s = 0; s + 1 < m; s++) if (weftIntact(s, t)) seg.push(t * m + s, t * m + s + 1);
    for (let t = 0; t + 1 < n; t++) for (let s = 0; s < m; s++) if (warpIntact(s, t)) seg.push(warpBase + t * m + s, warpBase + (t + 1) * m + s);
    this.yarns.geometry.setIndex(seg);
    const yc = this.yarns.geometry.getAttribute("color") as THREE.BufferAttribute;
    for (let t = 0; t < n; t++) {
      for (let s = 0; s < m; s++) {
        const i = t * m + s;
        const weft = d ? rgb(d.weftColours[t % Math.max(1, d.picks)] ?? 0xeeeeee) : [0.9, 0.9, 0.9];
        const warp = d ? rgb(d.warpColours[s % Math.max(1, d.ends)] ?? 0x2b3f7a) : [0.2, 0.3, 0.6];
        yc.setXYZ(i, weft[0], weft[1], weft[2]);
        if (ppp === 2) yc.setXYZ(warpBase + i, warp[0], warp[1], warp[2]);
      }
    }
    yc.needsUpdate = true;
    this.topology = f.topology;
  }

  update() {
    const f = this.fabric;
    const p = f.positions;
    if (!p) return;
    if (this.topology !== f.topology) this.rebuildTopology();
    const { m, n } = this;
    const count = m * n;
    const two = f.info.particlesPerPoint === 2;
    const pos = this.mesh.geometry.getAttribute("position") as THREE.BufferAttribute;
    const arr = pos.array as Float32Array;
    for (let i = 0; i < count; i++) {
      for (let a = 0; a < 3; a++) arr[3 * i + a] = two ? 0.5 * (p[3 * i + a] + p[3 * (count + i) + a]) : p[3 * i + a];
    }
    pos.needsUpdate = true;
    this.showFit();
    this.mesh.geometry.computeVertexNormals();
    this.mesh.geometry.computeBoundingSphere();
    const yp = this.yarns.geometry.getAttribute("position") as THREE.BufferAttribute;
    (yp.array as Float32Array).set(p.subarray(0, yp.array.length));
    yp.needsUpdate = true;
    this.yarns.geometry.computeBoundingSphere();
    // Torn links in red, between their two weave points (not the severed
    // links of points outside a panel's outline).
    const tp: number[] = [];
    const at = (i: number) => [arr[3 * i], arr[3 * i + 1], arr[3 * i + 2]];
    const out = (i: number) => this.absent !== null && this.absent[i] === 1;
    for (const l of f.tornWeft) {
      const t = Math.floor(l / (m - 1));
      const i = t * m + (l % (m - 1));
      if (!out(i) && !out(i + 1)) tp.push(...at(i), ...at(i + 1));
    }
    for (const l of f.tornWarp) if (!out(l) && !out(l + m)) tp.push(...at(l), ...at(l + m));
    this.tears.geometry.setAttribute("position", new THREE.Float32BufferAttribute(tp, 3));
    if (f.info.garment) this.drawSeams(at);
  }

  /** Each seam: a segment between consecutive holding stitches' midpoints, and each holding stitch's thread. */
  private drawSeams(at: (i: number) => number[]) {
    const sp: number[] = [];
    let k = 0;
    for (const seam of this.fabric.info.garment?.seams ?? []) {
      let last: number[] | null = null;
      for (let j = 0; j + 1 < seam.ends.length; j += 2, k++) {
        if (this.fabric.tornSeam.has(k)) {
          last = null;
          continue;
        }
        const [a, b] = [at(seam.ends[j]), at(seam.ends[j + 1])];
        const mid = [0, 1, 2].map((c) => 0.5 * (a[c] + b[c]));
        sp.push(...a, ...b);
        if (last) sp.push(...last, ...mid);
        last = mid;
      }
    }
    this.seams.geometry.setAttribute("position", new THREE.Float32BufferAttribute(sp, 3));
  }

  /** Colours every weave point by the picked plane of the fabric's last fit map, over its range: only when the map, the plane or the topology (which restores the draft's colours) changed. */
  showFit() {
    const fit = this.fabric.fit;
    const k = this.fitPlane;
    if (k === null || !fit || (this.coloured?.fit === fit && this.coloured.plane === k)) return;
    const [plane, lo, hi] = [fit.planes[k], fit.min[k], fit.max[k]];
    const col = this.mesh.geometry.getAttribute("color") as THREE.BufferAttribute;
    const span = hi > lo ? hi - lo : 1;
    for (let i = 0; i < Math.min(plane.length, col.count); i++) col.setXYZ(i, ...scaleColour((plane[i] - lo) / span));
    col.needsUpdate = true;
    this.coloured = { fit, plane: k };
  }

  /** Colours by fit-map plane `k`, or by the draft again (null). */
  setFit(k: number | null) {
    this.fitPlane = k;
    if (k === null) this.topology = -1; // the draft's colours, on the next update
  }

  /** The distinct colours of its present weave points (a probe for tests). */
  distinctColours(): number {
    const col = this.mesh.geometry.getAttribute("color") as THREE.BufferAttribute;
    const seen = new Set<string>();
    for (let i = 0; i < col.count; i++) {
      if (this.absent !== null && this.absent[i] === 1) continue;
      seen.add([col.getX(i), col.getY(i), col.getZ(i)].map((v) => Math.round(v * 255)).join(","));
    }
    return seen.size;
  }

  setScale(scale: Scale) {
    this.mesh.visible = scale === "panel";
    this.yarns.visible = scale === "yarn";
  }

  /** The weave point nearest a point on the panel mesh. */
  nearestPoint(hit: THREE.Intersection): { s: number; t: number } | null {
    if (!hit.face) return null;
    const pos = this.mesh.geometry.getAttribute("position") as THREE.BufferAttribute;
    let best = hit.face.a;
    let bestD = Infinity;
    for (const i of [hit.face.a, hit.face.b, hit.face.c]) {
      const d = new THREE.Vector3().fromBufferAttribute(pos, i).distanceTo(hit.point);
      if (d < bestD) {
        bestD = d;
        best = i;
      }
    }
    return { s: best % this.m, t: Math.floor(best / this.m) };
  }

  dispose() {
    this.mesh.geometry.dispose();
    this.yarns.geometry.dispose();
    this.tears.geometry.dispose();
    this.seams.geometry.dispose();
  }
}

/** A posed body collider's copy of its body's mesh. */
interface Posed {
  rest: THREE.BufferGeometry;
  geometry: THREE.BufferGeometry;
  /** Tags of the pose drawn, and of the pose the frames ask for. */
  shown: number;
  wanted: number;
  fetching: boolean;
}

/** A body as `View.drawnBodies` reports it. */
export interface DrawnBody {
  name: string;
  triangles: number;
  pose: number;
  shown: number;
  min: number[];
  max: number[];
}

export class View {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  private drawings = new Map<number, FabricDrawing>();
  /** The fit-map plane garments are coloured by (null: their drafts' colours). */
  fitPlane: number | null = null;
  private served = new Map<number, GeometryDrawing>();
  private pins = new THREE.Group();
  private colliders = new THREE.Group();
  private colliderKey = "";
  /** Body meshes by name, each fetched once (`GET …/bodies/{name}`). */
  private bodies = new Map<string, Promise<THREE.BufferGeometry | null>>();
  private bodyMaterial = new THREE.MeshStandardMaterial({ color: 0xcdbeaf, roughness: 0.75, metalness: 0 });
  /** Where body `name`'s GLB is; null: bodies are not drawn. */
  bodyUrl: ((name: string) => string) | null = null;
  /** Posed body colliders' copies of their meshes, by collider id. */
  private posed = new Map<number, Posed>();
  /** Where collider `id`'s posed vertices are; null: bodies drawn at rest. */
  poseUrl: ((id: number) => string) | null = null;
  scale: Scale = "panel";
  private framed = false;

  constructor(private canvas: HTMLCanvasElement) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    this.scene.background = new THREE.Color(0x1d2026);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
    this.camera.position.set(0.6, 1.5, 1.6);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 1.3, 0);
    this.controls.enableDamping = true;
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x445066, 1.2));
    const sun = new THREE.DirectionalLight(0xffffff, 2.0);
    sun.position.set(2, 4, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(4, 40, 0x5a6270, 0x353a44);
    this.scene.add(grid, this.pins, this.colliders);
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
    const loop = () => {
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  private resize() {
    const w = this.canvas.clientWidth || 800;
    const h = this.canvas.clientHeight || 600;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  /** Adds, removes and updates fabrics to match `fabrics`. */
  sync(fabrics: Map<number, FabricState>) {
    for (const [id, d] of this.drawings) {
      if (!fabrics.has(id) || fabrics.get(id) !== d.fabric) {
        this.scene.remove(d.group);
        d.dispose();
        this.drawings.delete(id);
      }
    }
    for (const [id, f] of fabrics) {
      if (!this.drawings.has(id)) {
        const d = new FabricDrawing(f);
        d.setScale(this.scale);
        d.setFit(this.fitPlane);
        this.drawings.set(id, d);
        this.scene.add(d.group);
      }
    }
  }

  update(f: FabricState) {
    const d = this.drawings.get(f.info.fabricId);
    if (!d) return;
    d.update();
    if (!this.framed && d.mesh.geometry.boundingSphere) {
      // Frame the first fabric seen.
      const b = d.mesh.geometry.boundingSphere;
      this.controls.target.copy(b.center);
      this.camera.position.copy(b.center).add(new THREE.Vector3(0.5, 0.25, 1.0).normalize().multiplyScalar(b.radius * 3.2 + 0.1));
      this.framed = true;
    }
    this.pins.clear();
    for (const dd of this.drawings.values()) {
      for (const p of dd.fabric.frame?.pins ?? []) {
        const r = 0.35 * Math.min(dd.fabric.info.warpSpacingM, dd.fabric.info.weftSpacingM);
        const m = new THREE.Mesh(new THREE.SphereGeometry(r, 8, 6), new THREE.MeshBasicMaterial({ color: 0xffc030 }));
        m.position.set(p.target?.x ?? 0, p.target?.y ?? 0, p.target?.z ?? 0);
        m.userData = { fabricId: dd.fabric.info.fabricId, pinId: p.pinId };
        this.pins.add(m);
      }
    }
    this.setColliders(f.frame?.colliders ?? []);
  }

  private setColliders(list: ColliderState[]) {
    // A new pose of a posed body rewrites its mesh in place; only a change
    // of collider, place or posed-or-not rebuilds them.
    for (const c of list) if (c.pose) this.wantPose(c.colliderId, c.pose);
    const key = JSON.stringify(list, (k, v) => (k === "pose" ? v !== 0 : typeof v === "bigint" ? v.toString() : v));
    if (key === this.colliderKey) return;
    this.colliderKey = key;
    this.colliders.clear();
    const mat = new THREE.MeshStandardMaterial({ color: 0x7aa2d6, transparent: true, opacity: 0.45 });
    for (const c of list) {
      const sh = c.collider?.shape;
      if (!sh) continue;
      let mesh: THREE.Object3D | null = null;
      if (sh.case === "sphere") {
        mesh = new THREE.Mesh(new THREE.SphereGeometry(sh.value.radius, 32, 16), mat);
        mesh.position.set(sh.value.center?.x ?? 0, sh.value.center?.y ?? 0, sh.value.center?.z ?? 0);
      } else if (sh.case === "box") {
        const h = sh.value.halfExtents;
        mesh = new THREE.Mesh(new THREE.BoxGeometry(2 * (h?.x ?? 0), 2 * (h?.y ?? 0), 2 * (h?.z ?? 0)), mat);
        mesh.position.set(sh.value.center?.x ?? 0, sh.value.center?.y ?? 0, sh.value.center?.z ?? 0);
        const r = sh.value.rotation;
        if (r) mesh.quaternion.set(r.x, r.y, r.z, r.w);
      } else if (sh.case === "capsule") {
        const a = new THREE.Vector3(sh.value.a?.x, sh.value.a?.y, sh.value.a?.z);
        const b = new THREE.Vector3(sh.value.b?.x, sh.value.b?.y, sh.value.b?.z);
        mesh = new THREE.Mesh(new THREE.CapsuleGeometry(sh.value.radius, a.distanceTo(b), 8, 16), mat);
        mesh.position.copy(a).add(b).multiplyScalar(0.5);
        mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), b.clone().sub(a).normalize());
      } else if (sh.case === "mesh") {
        const placed = new THREE.Group();
        const t = sh.value.translation;
        const r = sh.value.rotation;
        placed.position.set(t?.x ?? 0, t?.y ?? 0, t?.z ?? 0);
        if (r) placed.quaternion.set(r.x, r.y, r.z, r.w);
        placed.name = `body-${sh.value.body}`;
        const id = c.colliderId;
        const tag = c.pose;
        placed.userData = { colliderId: id, posed: tag !== 0 };
        void this.body(sh.value.body).then((g) => {
          if (g) placed.add(new THREE.Mesh(tag ? this.posedGeometry(id, tag, g) : g, this.bodyMaterial));
        });
        mesh = placed;
      } else if (sh.case === "plane") {
        const n = new THREE.Vector3(sh.value.normal?.x, sh.value.normal?.y, sh.value.normal?.z).normalize();
        mesh = new THREE.Mesh(new THREE.PlaneGeometry(3, 3), new THREE.MeshStandardMaterial({ color: 0x7aa2d6, transparent: true, opacity: 0.2, side: THREE.DoubleSide }));
        mesh.position.set(sh.value.point?.x ?? 0, sh.value.point?.y ?? 0, sh.value.point?.z ?? 0);
        mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), n);
      }
      if (mesh) this.colliders.add(mesh);
    }
  }

  /** Body `name`'s mesh, fetched on first use; null if it does not load. */
  private body(name: string): Promise<THREE.BufferGeometry | null> {
    let got = this.bodies.get(name);
    if (!got) {
      const url = this.bodyUrl?.(name);
      got = url
        ? new GLTFLoader().loadAsync(url).then((gltf) => {
            let g: THREE.BufferGeometry | null = null;
            gltf.scene.traverse((o) => {
              if (!g && o instanceof THREE.Mesh) g = o.geometry as THREE.BufferGeometry;
            });
            return g;
          }, () => null)
        : Promise.resolve(null);
      this.bodies.set(name, got);
    }
    return got;
  }

  /**
   * Collider `id`'s posed copy of `rest`, showing its last fetched pose
   * (at first its rest) and fetching pose `tag` if it shows another. The
   * copy's vertices are rewritten in place as poses arrive, so a body
   * streamed at any rate costs at most one fetch in flight.
   */
  private posedGeometry(id: number, tag: number, rest: THREE.BufferGeometry): THREE.BufferGeometry {
    let p = this.posed.get(id);
    if (!p || p.rest !== rest) {
      p = { rest, geometry: rest.clone(), shown: 0, wanted: tag, fetching: false };
      this.posed.set(id, p);
    }
    this.wantPose(id, tag);
    return p.geometry;
  }

  /** Collider `id`'s posed copy is to show pose `tag`: fetched unless shown or on its way. */
  private wantPose(id: number, tag: number) {
    const p = this.posed.get(id);
    if (!p) return;
    p.wanted = tag;
    if (p.shown !== tag && !p.fetching) void this.fetchPose(id, p);
  }

  /** Fetches collider `id`'s pose (`GET …/colliders/{id}/pose`) until it shows the one wanted. */
  private async fetchPose(id: number, p: Posed) {
    const url = this.poseUrl?.(id);
    if (!url) return;
    p.fetching = true;
    try {
      while (p.shown !== p.wanted) {
        const r = await fetch(url);
        if (!r.ok) break;
        const tag = Number(r.headers.get("x-twill-pose"));
        const v = new Float32Array(await r.arrayBuffer());
        const pos = p.geometry.getAttribute("position") as THREE.BufferAttribute;
        if (v.length !== pos.array.length) break;
        (pos.array as Float32Array).set(v);
        pos.needsUpdate = true;
        p.geometry.computeVertexNormals();
        p.geometry.computeBoundingBox();
        p.geometry.computeBoundingSphere();
        const before = p.shown;
        p.shown = tag;
        // The server is past the pose wanted: the next frame asks again.
        if (tag === before) break;
      }
    } finally {
      p.fetching = false;
    }
  }

  /** Body `name` changed (uploaded again): fetched anew when next drawn. */
  forgetBody(name: string) {
    this.bodies.delete(name);
    this.colliderKey = "";
  }

  /**
   * The bodies drawn now: name, triangles, the pose asked for and the one
   * drawn (tags, 0 at rest), and the drawn mesh's box in the body's frame.
   */
  drawnBodies(): DrawnBody[] {
    const out: DrawnBody[] = [];
    for (const c of this.colliders.children) {
      const m = c.children[0];
      if (c.name.startsWith("body-") && m instanceof THREE.Mesh) {
        const g = m.geometry as THREE.BufferGeometry;
        g.computeBoundingBox();
        const b = g.boundingBox ?? new THREE.Box3();
        const u = c.userData as { colliderId: number; posed: boolean };
        const p = u.posed ? this.posed.get(u.colliderId) : undefined;
        const [pose, shown] = p ? [p.wanted, p.shown] : [0, 0];
        out.push({ name: c.name.slice(5), triangles: (g.index?.count ?? 0) / 3, pose, shown, min: b.min.toArray(), max: b.max.toArray() });
      }
    }
    return out;
  }

  /** Each fabric drawn: its id, the triangles of its panel mesh, the torn links and the seam segments drawn. */
  drawnFabrics(): { id: number; triangles: number; tears: number; seams: number }[] {
    return [...this.drawings.entries()].map(([id, d]) => ({
      id,
      triangles: (d.mesh.geometry.index?.count ?? 0) / 3,
      tears: (d.tears.geometry.getAttribute("position")?.count ?? 0) / 2,
      seams: (d.seams.geometry.getAttribute("position")?.count ?? 0) / 2,
    }));
  }

  /** A fit map arrived for `f`: its colours, where a plane is picked. */
  updateFit(f: FabricState) {
    this.drawings.get(f.info.fabricId)?.showFit();
  }

  /** Colours garments by fit-map plane `k` (FitFrame order), or by their drafts (null). */
  setFit(k: number | null) {
    this.fitPlane = k;
    for (const d of this.drawings.values()) d.setFit(k);
  }

  /** Each garment drawn by a fit map: its id and the distinct colours of its points. */
  fitColours(): { id: number; colours: number }[] {
    return [...this.drawings.entries()]
      .filter(([, d]) => d.fitPlane !== null && d.fabric.fit !== null)
      .map(([id, d]) => ({ id, colours: d.distinctColours() }));
  }

  /** Moves the camera toward its target, keeping `keep` of the distance. */
  zoom(keep: number) {
    this.camera.position.sub(this.controls.target).multiplyScalar(keep).add(this.controls.target);
  }

  /** Look at `at` from `distance` in front of it and a little above. */
  aim(at: THREE.Vector3, distance: number) {
    this.controls.target.copy(at);
    this.camera.position.set(at.x + 0.4 * distance, at.y + 0.3 * distance, at.z + distance);
    this.controls.update();
  }

  setScale(scale: Scale) {
    this.scale = scale;
    for (const d of this.drawings.values()) {
      d.setScale(scale);
      d.group.visible = scale !== "server";
    }
    for (const g of this.served.values()) g.group.visible = scale === "server";
  }

  /** Draws a fabric from server geometry. */
  updateGeometry(fabricId: number, g: GeometryState) {
    let d = this.served.get(fabricId);
    if (!d) {
      d = new GeometryDrawing();
      this.served.set(fabricId, d);
      this.scene.add(d.group);
    }
    d.group.visible = this.scale === "server";
    d.update(g);
  }

  private ray(ev: { clientX: number; clientY: number }): THREE.Raycaster {
    const r = this.canvas.getBoundingClientRect();
    const ndc = new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(ndc, this.camera);
    return ray;
  }

  /** The fabric and weave point under the pointer. */
  pickPoint(ev: { clientX: number; clientY: number }): { fabricId: number; s: number; t: number; point: THREE.Vector3 } | null {
    const ray = this.ray(ev);
    let best: { fabricId: number; s: number; t: number; point: THREE.Vector3; d: number } | null = null;
    for (const [id, d] of this.drawings) {
      const hits = ray.intersectObject(d.mesh, false);
      if (hits.length && (!best || hits[0].distance < best.d)) {
        const p = d.nearestPoint(hits[0]);
        if (p) best = { fabricId: id, ...p, point: hits[0].point, d: hits[0].distance };
      }
    }
    return best;
  }

  /** The pin within 12 px of the pointer on screen, nearest first. */
  pickPin(ev: { clientX: number; clientY: number }): { fabricId: number; pinId: number; at: THREE.Vector3 } | null {
    const r = this.canvas.getBoundingClientRect();
    let best: { fabricId: number; pinId: number; at: THREE.Vector3; d: number } | null = null;
    for (const o of this.pins.children) {
      const v = o.position.clone().project(this.camera);
      const x = r.left + ((v.x + 1) / 2) * r.width;
      const y = r.top + ((1 - v.y) / 2) * r.height;
      const d = Math.hypot(x - ev.clientX, y - ev.clientY);
      if (d < 12 && (!best || d < best.d)) {
        const u = o.userData as { fabricId: number; pinId: number };
        best = { ...u, at: o.position.clone(), d };
      }
    }
    return best && { fabricId: best.fabricId, pinId: best.pinId, at: best.at };
  }

  /** Where the pointer ray meets the plane through `through` facing the camera. */
  onViewPlane(ev: { clientX: number; clientY: number }, through: THREE.Vector3): THREE.Vector3 | null {
    const normal = this.camera.getWorldDirection(new THREE.Vector3());
    const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(normal, through);
    return this.ray(ev).ray.intersectPlane(plane, new THREE.Vector3());
  }

  /** The centre of the fabrics' bounding spheres (for cut strokes). */
  fabricCentre(): THREE.Vector3 {
    for (const d of this.drawings.values()) if (d.mesh.geometry.boundingSphere) return d.mesh.geometry.boundingSphere.center.clone();
    return this.controls.target.clone();
  }

  viewDirection(): THREE.Vector3 {
    return this.camera.getWorldDirection(new THREE.Vector3());
  }
}
