import { encodeEnd, encodeFrame, encodeSchema, MAX_NAME_BYTES, MAX_NAMES } from "./Protocol";

/**
 * A sender into a live room (docs/live.md): one WebSocket to `/live/ROOM?token=SENDER_TOKEN`,
 * one stream whose schema is sent on connecting, then `send(values, head, timeMs)` frames.
 * Names longer than the protocol allows, and names past its limit, are left out (`names` is
 * what goes); `values` are given aligned with the names passed to the constructor.
 *
 * The page's senders use it: "broadcast my sliders" (`SliderBroadcast`) and "send my face"
 * (`FaceSend`).
 */

export type LiveSenderState = "off" | "connecting" | "on" | "refused";

export class LiveSender {
  readonly names: string[];
  readonly head: boolean;
  private readonly index: Int32Array;
  private readonly values: Float64Array;
  private readonly headScratch: [number, number, number] = [0, 0, 0];
  private readonly stream = Math.floor(Math.random() * 2 ** 32);
  private ws: WebSocket | null = null;
  private seq = 0;
  sent = 0;
  state: LiveSenderState = "off";
  refusal: string | null = null;
  /** called when the connection opens (after the schema went) and when it closes */
  onState: ((sender: LiveSender) => void) | null = null;

  constructor(private readonly url: string, names: readonly string[], options: { head?: boolean } = {}) {
    const enc = new TextEncoder();
    const kept = names.map((n, i) => [n, i] as const).filter(([n]) => enc.encode(n).byteLength <= MAX_NAME_BYTES).slice(0, MAX_NAMES);
    this.names = kept.map(([n]) => n);
    this.index = Int32Array.from(kept, ([, i]) => i);
    this.values = new Float64Array(this.names.length);
    this.head = options.head ?? false;
  }

  start(): void {
    if (this.ws !== null) return;
    this.state = "connecting";
    this.refusal = null;
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      ws.send(encodeSchema({ stream: this.stream, names: this.names, head: this.head, gaze: false }));
      this.state = "on";
      this.onState?.(this);
    };
    ws.onclose = (e: CloseEvent) => {
      this.ws = null;
      if (e.code >= 4400 && e.code < 4500) {
        this.state = "refused";
        this.refusal = `${e.code} ${e.reason}`;
      } else this.state = "off";
      this.onState?.(this);
    };
  }

  stop(): void {
    const ws = this.ws;
    this.state = "off";
    if (ws !== null && ws.readyState === WebSocket.OPEN) ws.send(encodeEnd(this.stream));
    ws?.close();
  }

  /** One frame: `src` aligned with the constructor's names (clipped to [0, 1], NaN as 0), the head's
   * yaw, pitch, roll radians (sent when the stream has a head), the capture time (ms of
   * `Date.now()`'s clock). False when not connected. */
  send(src: ArrayLike<number>, head: ArrayLike<number> | null, timeMs: number): boolean {
    const ws = this.ws;
    if (ws === null || ws.readyState !== WebSocket.OPEN) return false;
    for (let i = 0; i < this.values.length; i++) {
      const v = (src[this.index[i] as number] as number | undefined) ?? 0;
      this.values[i] = v > 1 ? 1 : v > 0 ? v : 0;
    }
    let h: [number, number, number] | null = null;
    if (this.head) {
      h = this.headScratch;
      for (let k = 0; k < 3; k++) {
        const a = head === null ? 0 : ((head[k] as number | undefined) ?? 0);
        h[k] = Number.isNaN(a) ? 0 : Math.min(Math.PI, Math.max(-Math.PI, a));
      }
    }
    ws.send(encodeFrame({ stream: this.stream, seq: ++this.seq, timeUs: Math.round(timeMs * 1000), values: this.values, head: h, gaze: null }));
    this.sent++;
    return true;
  }
}
