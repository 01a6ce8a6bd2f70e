import { encodeEnd, encodeFrame, encodeSchema, MAX_NAME_BYTES, MAX_NAMES } from "./Protocol";

/**
 * "Broadcast my sliders": the viewer's own panel as a sender into a room it owns (the page
 * opened with the room's sender token). While on, the panel's control values go out at
 * `rate` Hz as one stream (its names: the rig's control names), with the local clock as the
 * capture time.
 */

export interface SliderBroadcastOptions {
  /** frames per second */
  rate?: number;
}

export const SLIDER_BROADCAST_DEFAULTS: Required<SliderBroadcastOptions> = { rate: 30 };

export class SliderBroadcast {
  readonly options: Required<SliderBroadcastOptions>;
  readonly names: string[];
  private readonly index: Int32Array;
  private readonly values: Float64Array;
  private readonly stream = Math.floor(Math.random() * 2 ** 32);
  private ws: WebSocket | null = null;
  private timer: ReturnType<typeof setInterval> | null = null;
  private seq = 0;
  sent = 0;
  state: "off" | "connecting" | "on" | "refused" = "off";
  refusal: string | null = null;

  /** `read()` returns the panel's values, aligned with `names` */
  constructor(private readonly url: string, names: readonly string[], private readonly read: () => ArrayLike<number>, options: SliderBroadcastOptions = {}) {
    this.options = { ...SLIDER_BROADCAST_DEFAULTS, ...options };
    const enc = new TextEncoder();
    const kept = names.map((n, i) => [n, i] as const).filter(([n]) => enc.encode(n).byteLength <= MAX_NAME_BYTES).slice(0, MAX_NAMES);
    this.names = kept.map(([n]) => n);
    this.index = Int32Array.from(kept, ([, i]) => i);
    this.values = new Float64Array(this.names.length);
  }

  start(): void {
    if (this.ws !== null) return;
    this.state = "connecting";
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      ws.send(encodeSchema({ stream: this.stream, names: this.names, head: false, gaze: false }));
      this.state = "on";
      this.timer = setInterval(() => this.tick(), 1000 / this.options.rate);
    };
    ws.onclose = (e: CloseEvent) => {
      if (this.timer !== null) clearInterval(this.timer);
      this.timer = null;
      this.ws = null;
      if (e.code >= 4400 && e.code < 4500) {
        this.state = "refused";
        this.refusal = `${e.code} ${e.reason}`;
      } else if (this.state !== "off") this.state = "off";
    };
  }

  stop(): void {
    const ws = this.ws;
    this.state = "off";
    if (ws !== null && ws.readyState === WebSocket.OPEN) ws.send(encodeEnd(this.stream));
    ws?.close();
  }

  private tick(): void {
    const ws = this.ws;
    if (ws === null || ws.readyState !== WebSocket.OPEN) return;
    const src = this.read();
    for (let i = 0; i < this.values.length; i++) this.values[i] = Math.min(1, Math.max(0, (src[this.index[i] as number] as number | undefined) ?? 0));
    ws.send(encodeFrame({ stream: this.stream, seq: ++this.seq, timeUs: Math.round(Date.now() * 1000), values: this.values, head: null, gaze: null }));
    this.sent++;
  }
}
