import { CapturePerformance } from "./CapturePerformance";
import { ControlPanel } from "./ControlPanel";
import { LiveSession } from "./LiveSession";
import type { Performance } from "./Performance";
import { ShiwaTimeline } from "./ShiwaTimeline";
import { TestHook } from "./TestHook";
import { Viewer } from "./Viewer";

const params = new URLSearchParams(location.search);
const container = document.getElementById("viewport") ?? document.body;
const status = document.getElementById("status");
const readout = document.getElementById("readout");
const viewer = new Viewer(container, { continuous: params.get("continuous") === "1" });
// ?overlay=0 hides the status and the readout (clean pictures for the image tests)
if (params.get("overlay") === "0") for (const el of [status, readout]) el?.remove();

function say(text: string): void {
  if (status !== null) status.textContent = text;
}

function known(name: string): boolean {
  return viewer.driver?.controlMap.has(name) ?? false;
}

function start(p: Performance): void {
  viewer.play(p);
  say(p.unknownNames.length > 0 ? `${p.label}: ignoring names the rig does not know: ${p.unknownNames.slice(0, 8).join(", ")}${p.unknownNames.length > 8 ? ", …" : ""}` : "");
}

async function loadRig(data: ArrayBuffer | string): Promise<void> {
  const asset = typeof data === "string" ? await viewer.loader.load(data) : await viewer.loader.parse(data);
  viewer.stop();
  viewer.setAsset(asset);
  panel.build();
  const panelElement = document.getElementById("panel");
  if (params.get("panel") === "0") panelElement?.remove();
  viewer.rightInset = params.get("panel") === "0" || panelElement === null ? 0 : panelElement.offsetWidth;
  viewer.resize();
  const overfull = viewer.driver?.wrinkles?.overfull ?? 0;
  say("");
  if (overfull > 0) say(`${overfull} wrinkle-region memberships beyond the two slots per vertex are not shown`);
}

async function playDemo(): Promise<void> {
  const r = await fetch("timeline/demo.json");
  if (!r.ok) throw new Error(`expected the demo timeline at timeline/demo.json, got HTTP ${r.status}`);
  start(new ShiwaTimeline(await r.json(), { label: "demo", knownControls: known }));
}

/** A file chosen or dropped: a rig (.glb), a Live Link Face / plain CSV, or a shiwa timeline. */
async function openFile(file: File): Promise<void> {
  const name = file.name.toLowerCase();
  if (name.endsWith(".glb")) {
    await loadRig(await file.arrayBuffer());
    if (status?.textContent === "") say(`loaded ${file.name}`);
  } else if (name.endsWith(".csv")) {
    start(CapturePerformance.fromCsv(await file.text(), { label: file.name, knownControls: known }));
  } else if (name.endsWith(".json")) {
    // a shiwa timeline has keyframes; plain capture JSON has frames (docs/formats.md)
    const data: unknown = JSON.parse(await file.text());
    const isCapture = Array.isArray(data) || (typeof data === "object" && data !== null && "frames" in data && !("keyframes" in data));
    start(isCapture ? CapturePerformance.fromJson(data, { label: file.name, knownControls: known }) : new ShiwaTimeline(data, { label: file.name, knownControls: known }));
  } else {
    throw new Error(`expected a .glb rig, a .csv capture, or a .json shiwa timeline or capture, got ${file.name}`);
  }
}

function report(e: unknown): void {
  const text = e instanceof Error ? e.message : String(e);
  say(text);
  hook.error = text;
  console.warn("shiwa:", text);
}

const picker = document.createElement("input");
picker.type = "file";
picker.accept = ".glb,.csv,.json";
picker.style.display = "none";
document.body.appendChild(picker);
picker.addEventListener("change", () => {
  const f = picker.files?.[0];
  if (f !== undefined) openFile(f).catch(report);
  picker.value = "";
});

/** the same page in "send my face" mode, in the same room */
function sendFace(): void {
  const q = new URLSearchParams(params);
  q.set("track", "1");
  location.search = q.toString();
}

const panel = new ControlPanel(viewer, { playDemo: () => void playDemo().catch(report), openFile: () => picker.click(), sendFace });

window.addEventListener("dragover", (e) => {
  e.preventDefault();
  document.body.classList.add("dragging");
});
window.addEventListener("dragleave", () => document.body.classList.remove("dragging"));
window.addEventListener("drop", (e) => {
  e.preventDefault();
  document.body.classList.remove("dragging");
  const f = e.dataTransfer?.files[0];
  if (f !== undefined) openFile(f).then(() => hook.dropped++, report);
});

let lastReadout = 0;
viewer.onFrame = (v) => {
  panel.refresh();
  const now = performance.now();
  if (readout !== null && now - lastReadout > 500) {
    lastReadout = now;
    const s = v.stats;
    readout.textContent = `update ${s.updateMs.toFixed(3)} ms · frame ${s.frameMs.toFixed(1)} ms (${s.fps.toFixed(0)} fps)${v.options.continuous ? "" : " on demand"} · wrinkles ${v.frame.mode}`;
  }
};

const hook = Object.assign(TestHook.install(viewer, panel, loadRig, playDemo), { dropped: 0 });
const rigUrl = params.get("rig") ?? "rig.glb";
say("loading the rig…");
/** ?track=1: "send my face", the webcam tracked in the page (loaded only in this mode) */
async function startTracking(): Promise<void> {
  const [{ FaceSend }, { ExpressionSolver, EXPRESSION_SOLVER_DEFAULTS }, { SolverBasis }] = await Promise.all([import("./FaceSend"), import("./ExpressionSolver"), import("./SolverBasis")]);
  let solver = null;
  try {
    const r = await fetch("track/basis.json");
    if (!r.ok) throw new Error(`expected the solver's basis at track/basis.json, got HTTP ${r.status}: ${(await r.text()).trim()}`);
    // ?fov=DEG: the camera's vertical field of view (a webcam's is 40-60; 0: no perspective)
    const fov = Number(params.get("fov") ?? EXPRESSION_SOLVER_DEFAULTS.fovY);
    if (!(fov >= 0 && fov < 179)) throw new Error(`?fov: expected a vertical field of view in [0, 179) degrees, got ${params.get("fov")}`);
    solver = new ExpressionSolver(SolverBasis.fromJson(await r.json()), { fovY: fov });
  } catch (e) {
    say(`send my face: no solver, the points are tracked but not read (${e instanceof Error ? e.message : String(e)})`);
  }
  Object.assign(hook, { track: FaceSend.run(viewer, params, say, solver) });
}

loadRig(rigUrl)
  .then(async () => {
    if (params.get("track") === "1") await startTracking();
    // ?room=R&token=T: play a live room, or broadcast the sliders into it (docs/live.md)
    else Object.assign(hook, { live: LiveSession.start(viewer, params, say) });
    hook.ready = true;
  })
  .catch(report);
