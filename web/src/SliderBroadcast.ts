import { LiveSender, type LiveSenderState } from "./LiveSender";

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
  private readonly sender: LiveSender;
  private timer: ReturnType<typeof setInterval> | null = null;

  /** `read()` returns the panel's values, aligned with `names` */
  constructor(url: string, names: readonly string[], private readonly read: () => ArrayLike<number>, options: SliderBroadcastOptions = {}) {
    this.options = { ...SLIDER_BROADCAST_DEFAULTS, ...options };
    this.sender = new LiveSender(url, names);
    this.sender.onState = (s) => {
      if (s.state === "on" && this.timer === null) this.timer = setInterval(() => this.sender.send(this.read(), null, Date.now()), 1000 / this.options.rate);
      else if (s.state !== "on" && this.timer !== null) {
        clearInterval(this.timer);
        this.timer = null;
      }
    };
  }

  get names(): readonly string[] {
    return this.sender.names;
  }

  get state(): LiveSenderState {
    return this.sender.state;
  }

  get refusal(): string | null {
    return this.sender.refusal;
  }

  get sent(): number {
    return this.sender.sent;
  }

  start(): void {
    this.sender.start();
  }

  stop(): void {
    this.sender.stop();
  }
}
