import { LiveLink } from "./LiveLink";
import { SliderBroadcast } from "./SliderBroadcast";
import type { Viewer } from "./Viewer";

/**
 * The page's live link, from `?room=R&token=T`: with a viewer token the face plays the room's
 * stream (`LiveLink`) and an overlay shows fps, latency, loss and the buffer; with the room's
 * sender token the page offers the "broadcast my sliders" switch (`SliderBroadcast`).
 * `window.shiwa.live` exposes the state to scripts and the browser tests.
 */

export interface LiveHook {
  role: "viewer" | "sender";
  state(): string;
  text(): string;
  stats(): Record<string, number>;
  broadcast(on: boolean): void;
}

export class LiveSession {
  static start(viewer: Viewer, params: URLSearchParams, say: (text: string) => void): LiveHook | null {
    const room = params.get("room");
    const token = params.get("token");
    if (room === null || token === null) return null;
    const url = LiveLink.roomUrl(location, room, token);
    const overlay = document.createElement("div");
    overlay.id = "live";
    overlay.style.cssText = "position:absolute;right:8px;bottom:8px;padding:4px 8px;background:rgba(0,0,0,.55);border-radius:4px;font-variant-numeric:tabular-nums;";
    if (params.get("overlay") !== "0") document.body.appendChild(overlay);
    if (token.startsWith("v1.s.")) return LiveSession.sender(viewer, url, overlay);
    const link = new LiveLink(url, { label: `live ${room}`, knownControls: (n) => viewer.driver?.controlMap.has(n) ?? false });
    link.onSchema = (l) => {
      viewer.play(l);
      if (l.unknownNames.length > 0) say(`live: ignoring names the rig does not know: ${l.unknownNames.slice(0, 8).join(", ")}`);
    };
    link.connect();
    const show = () => {
      overlay.textContent = link.describe();
      overlay.style.color = link.state === "stalled" || link.state === "refused" ? "#f5b971" : "";
      if (link.state === "stalled") viewer.invalidate();
    };
    setInterval(show, 250);
    show();
    return {
      role: "viewer",
      state: () => link.state,
      text: () => link.describe(),
      stats: () => ({ ...link.stats }),
      broadcast: () => undefined,
    };
  }

  private static sender(viewer: Viewer, url: string, overlay: HTMLElement): LiveHook {
    const names = viewer.driver?.controlMap.names ?? [];
    const cast = new SliderBroadcast(url, names, () => viewer.controls);
    const label = document.createElement("label");
    const box = document.createElement("input");
    box.type = "checkbox";
    label.append(box, " broadcast my sliders");
    const state = document.createElement("span");
    overlay.append(label, state);
    const show = () => (state.textContent = cast.state === "off" ? "" : ` · ${cast.state}${cast.refusal !== null ? ` (${cast.refusal})` : ""} · ${cast.sent} frames`);
    const set = (on: boolean) => {
      box.checked = on;
      if (on) cast.start();
      else cast.stop();
    };
    box.addEventListener("change", () => set(box.checked));
    setInterval(show, 250);
    return { role: "sender", state: () => cast.state, text: () => overlay.textContent ?? "", stats: () => ({ sent: cast.sent }), broadcast: set };
  }
}
