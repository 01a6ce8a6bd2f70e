/**
 * The room sender both "broadcast my sliders" and "send my face" use: the schema first, then
 * frames whose values are clipped to [0, 1] (NaN as 0) and whose head angles are clipped to
 * [-pi, pi]; refusals keep their close code and reason.
 */
import { afterEach, beforeEach, describe, expect, it } from "vitest";
import { LiveSender } from "../../src/LiveSender";
import { decode, type FrameMessage, type SchemaMessage } from "../../src/Protocol";

/** A WebSocket stand-in: records what is sent, opens and closes on demand. */
class FakeSocket {
  static readonly OPEN = 1;
  static last: FakeSocket | null = null;
  readyState = 0;
  binaryType = "blob";
  sent: ArrayBuffer[] = [];
  onopen: (() => void) | null = null;
  onclose: ((e: { code: number; reason: string }) => void) | null = null;
  constructor(readonly url: string) {
    FakeSocket.last = this;
  }
  open(): void {
    this.readyState = FakeSocket.OPEN;
    this.onopen?.();
  }
  send(data: Uint8Array | ArrayBuffer): void {
    const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
    this.sent.push(bytes.slice().buffer);
  }
  close(code = 1000, reason = ""): void {
    this.readyState = 3;
    this.onclose?.({ code, reason });
  }
}

const g = globalThis as unknown as { WebSocket: unknown };
let saved: unknown;
beforeEach(() => {
  saved = g.WebSocket;
  g.WebSocket = FakeSocket;
});
afterEach(() => {
  g.WebSocket = saved;
});

function socket(): FakeSocket {
  const s = FakeSocket.last;
  if (s === null) throw new Error("expected the sender to open a WebSocket, got none");
  return s;
}

describe("LiveSender", () => {
  it("sends the schema on connecting, then clipped frames with the head", () => {
    const sender = new LiveSender("ws://h/live/r?token=t", ["jawOpen", "x".repeat(65), "mouthSmileLeft"], { head: true });
    expect(sender.names).toEqual(["jawOpen", "mouthSmileLeft"]); // a name over 64 bytes is left out
    expect(sender.send([1, 1, 1], null, 0)).toBe(false); // not connected yet
    sender.start();
    socket().open();
    expect(sender.state).toBe("on");
    const schema = decode(socket().sent[0] as ArrayBuffer) as SchemaMessage;
    expect(schema).toMatchObject({ kind: "schema", names: ["jawOpen", "mouthSmileLeft"], head: true, gaze: false });
    expect(sender.send([1.7, 0.5, Number.NaN], [4, -0.25, Number.NaN], 1500.25)).toBe(true);
    const frame = decode(socket().sent[1] as ArrayBuffer) as FrameMessage;
    expect(frame.stream).toBe(schema.stream);
    expect(frame.seq).toBe(1);
    expect(frame.timeUs).toBe(1500250);
    expect(Array.from(frame.values)).toEqual([1, 0]); // 1.7 clipped; the NaN of the third (kept) name as 0
    expect(frame.head?.[0]).toBeCloseTo(Math.PI, 3);
    expect(frame.head?.[1]).toBeCloseTo(-0.25, 3);
    expect(frame.head?.[2]).toBe(0);
    expect(sender.sent).toBe(1);
  });

  it("reports a refusal with its code and reason, and ends its stream when stopped", () => {
    const refused = new LiveSender("ws://h/live/r?token=bad", ["jawOpen"]);
    refused.start();
    socket().close(4401, "bad-signature");
    expect(refused.state).toBe("refused");
    expect(refused.refusal).toBe("4401 bad-signature");

    const sender = new LiveSender("ws://h/live/r?token=t", ["jawOpen"]);
    sender.start();
    socket().open();
    const ws = socket();
    sender.stop();
    expect(sender.state).toBe("off");
    expect(decode(ws.sent[ws.sent.length - 1] as ArrayBuffer).kind).toBe("end");
  });
});
