/**
 * The live link's wire format (docs/live-protocol.md), the twin of `shiwa.live.protocol`:
 * binary, versioned, little-endian. Every message starts with
 * `u8 version (1) | u8 kind (1 schema, 2 frame, 3 end) | u16 flags | u32 stream`.
 * Both codecs are held to the shared vectors in test/fixtures/live-vectors.json.
 */

export const VERSION = 1;
export const SCHEMA = 1;
export const FRAME = 2;
export const END = 3;
export const FLAG_HEAD = 1;
export const FLAG_GAZE = 2;
export const MAX_MESSAGE = 4096;
export const MAX_NAMES = 256;
export const MAX_NAME_BYTES = 64;
const HEADER = 8;
const FRAME_HEAD = 14;
const Q_VALUE = 65535;
const Q_ANGLE = 32767;

/** A malformed message; the message names the field and what came. */
export class ProtocolError extends Error {
  override readonly name = "ProtocolError";
}

export interface SchemaMessage {
  kind: "schema";
  stream: number;
  names: string[];
  head: boolean;
  gaze: boolean;
}

export interface FrameMessage {
  kind: "frame";
  stream: number;
  seq: number;
  /** capture time, microseconds of the sender's clock (exact below 2^53) */
  timeUs: number;
  /** one value in [0, 1] per schema name */
  values: Float64Array;
  /** yaw, pitch, roll radians, or null */
  head: [number, number, number] | null;
  /** left yaw, left pitch, right yaw, right pitch radians, or null */
  gaze: [number, number, number, number] | null;
}

export interface EndMessage {
  kind: "end";
  stream: number;
}

export type Message = SchemaMessage | FrameMessage | EndMessage;

const utf8 = new TextDecoder("utf-8", { fatal: true });
const utf8Encoder = new TextEncoder();

export function frameSize(count: number, head: boolean, gaze: boolean): number {
  return HEADER + FRAME_HEAD + 2 * count + (head ? 6 : 0) + (gaze ? 8 : 0);
}

function printable(name: string): boolean {
  // no control characters (C0, DEL, C1), no outer spaces, as Python's str.isprintable() for these
  return name.trim() === name && !/[\u0000-\u001f\u007f-\u009f\u2028\u2029]/u.test(name);
}

/** The message in `data`; a `ProtocolError` naming the fault otherwise (never another error). */
export function decode(data: ArrayBuffer | Uint8Array): Message {
  const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
  const n = bytes.byteLength;
  if (n < HEADER) throw new ProtocolError(`message: truncated, expected at least ${HEADER} header bytes, got ${n}`);
  if (n > MAX_MESSAGE) throw new ProtocolError(`message: oversized, expected at most ${MAX_MESSAGE} bytes, got ${n}`);
  const view = new DataView(bytes.buffer, bytes.byteOffset, n);
  const version = view.getUint8(0);
  const kind = view.getUint8(1);
  const flags = view.getUint16(2, true);
  const stream = view.getUint32(4, true);
  if (version !== VERSION) throw new ProtocolError(`version: expected ${VERSION}, got ${version}`);
  if (kind !== SCHEMA && kind !== FRAME && kind !== END) throw new ProtocolError(`kind: expected 1 (schema), 2 (frame) or 3 (end), got ${kind}`);
  if ((flags & ~(FLAG_HEAD | FLAG_GAZE)) !== 0) throw new ProtocolError(`flags: expected only bits 0x3 (head, gaze), got 0x${flags.toString(16)}`);
  const head = (flags & FLAG_HEAD) !== 0;
  const gaze = (flags & FLAG_GAZE) !== 0;
  if (kind === END) {
    if (flags !== 0) throw new ProtocolError(`flags: expected 0 on an end message, got 0x${flags.toString(16)}`);
    if (n !== HEADER) throw new ProtocolError(`end: expected ${HEADER} bytes, got ${n}`);
    return { kind: "end", stream };
  }
  if (kind === SCHEMA) {
    let at = HEADER;
    if (n < at + 2) throw new ProtocolError(`schema: truncated, expected a name count at byte ${at}, got ${n} bytes`);
    const count = view.getUint16(at, true);
    at += 2;
    if (count === 0 || count > MAX_NAMES) throw new ProtocolError(`schema: expected 1 to ${MAX_NAMES} names, got a count of ${count}`);
    const names: string[] = [];
    for (let i = 0; i < count; i++) {
      if (at >= n) throw new ProtocolError(`schema: truncated at name ${i} of ${count} (byte ${at})`);
      const size = view.getUint8(at);
      at += 1;
      if (size === 0 || size > MAX_NAME_BYTES) throw new ProtocolError(`schema: name ${i}: expected 1 to ${MAX_NAME_BYTES} bytes, got a length of ${size}`);
      if (at + size > n) throw new ProtocolError(`schema: truncated inside name ${i} (needs ${size} bytes at ${at}, message has ${n})`);
      let name: string;
      try {
        name = utf8.decode(bytes.subarray(at, at + size));
      } catch {
        throw new ProtocolError(`schema: name ${i} is not UTF-8`);
      }
      if (!printable(name)) throw new ProtocolError(`schema: name ${i}: expected a printable name without outer spaces, got ${JSON.stringify(name)}`);
      names.push(name);
      at += size;
    }
    if (at !== n) throw new ProtocolError(`schema: expected ${at} bytes for ${count} names, got ${n} (trailing bytes)`);
    if (new Set(names).size !== count) throw new ProtocolError("schema: expected each name once, got a duplicate");
    return { kind: "schema", stream, names, head, gaze };
  }
  if (n < HEADER + FRAME_HEAD) throw new ProtocolError(`frame: truncated, expected at least ${HEADER + FRAME_HEAD} bytes, got ${n}`);
  const seq = view.getUint32(8, true);
  const time = view.getBigUint64(12, true);
  const count = view.getUint16(20, true);
  if (count === 0 || count > MAX_NAMES) throw new ProtocolError(`frame: expected 1 to ${MAX_NAMES} values, got a count of ${count}`);
  if (time > 0x7fffffffffffffffn) throw new ProtocolError(`frame: capture time out of range: ${time} us (expected < 2^63)`);
  const want = frameSize(count, head, gaze);
  if (n !== want) throw new ProtocolError(`frame: ${n < want ? "truncated" : "trailing bytes"}: expected ${want} bytes for ${count} values (flags 0x${flags.toString(16)}), got ${n}`);
  const values = new Float64Array(count);
  let at = HEADER + FRAME_HEAD;
  for (let i = 0; i < count; i++, at += 2) values[i] = view.getUint16(at, true) / Q_VALUE;
  const angles = (k: number, what: string): number[] => {
    const out: number[] = [];
    for (let i = 0; i < k; i++, at += 2) {
      const q = view.getInt16(at, true);
      if (q === -32768) throw new ProtocolError(`frame: ${what} angle out of range (-32768; angles are within +-32767 = +-pi)`);
      out.push((q / Q_ANGLE) * Math.PI);
    }
    return out;
  };
  const h = head ? (angles(3, "head") as [number, number, number]) : null;
  const g = gaze ? (angles(4, "gaze") as [number, number, number, number]) : null;
  return { kind: "frame", stream, seq, timeUs: Number(time), values, head: h, gaze: g };
}

/** Round half to even, as numpy's rint and Python's round: both codecs quantize alike. */
function rint(x: number): number {
  const r = Math.round(x);
  return Math.abs(x % 1) === 0.5 && r % 2 !== 0 ? r - 1 : r;
}

function header(view: DataView, kind: number, flags: number, stream: number): void {
  if (!Number.isInteger(stream) || stream < 0 || stream >= 2 ** 32) throw new ProtocolError(`stream: expected an integer in [0, 2^32), got ${stream}`);
  view.setUint8(0, VERSION);
  view.setUint8(1, kind);
  view.setUint16(2, flags, true);
  view.setUint32(4, stream, true);
}

export function encodeSchema(m: Omit<SchemaMessage, "kind">): Uint8Array {
  if (m.names.length === 0 || m.names.length > MAX_NAMES) throw new ProtocolError(`names: expected 1 to ${MAX_NAMES} control names, got ${m.names.length}`);
  if (new Set(m.names).size !== m.names.length) throw new ProtocolError("names: expected each name once, got duplicates");
  const encoded = m.names.map((name) => {
    if (name.length === 0 || !printable(name)) throw new ProtocolError(`names: expected non-empty printable names without outer spaces, got ${JSON.stringify(name)}`);
    const b = utf8Encoder.encode(name);
    if (b.byteLength > MAX_NAME_BYTES) throw new ProtocolError(`names: expected names of at most ${MAX_NAME_BYTES} UTF-8 bytes, got ${name.slice(0, 20)}...`);
    return b;
  });
  const size = HEADER + 2 + encoded.reduce((s, b) => s + 1 + b.byteLength, 0);
  if (size > MAX_MESSAGE) throw new ProtocolError(`schema: expected at most ${MAX_MESSAGE} bytes, got ${size} (shorter or fewer names)`);
  const out = new Uint8Array(size);
  const view = new DataView(out.buffer);
  header(view, SCHEMA, (m.head ? FLAG_HEAD : 0) | (m.gaze ? FLAG_GAZE : 0), m.stream);
  view.setUint16(HEADER, m.names.length, true);
  let at = HEADER + 2;
  for (const b of encoded) {
    out[at++] = b.byteLength;
    out.set(b, at);
    at += b.byteLength;
  }
  return out;
}

/** A frame's bytes; values outside [0, 1] (or NaN) and angles outside [-pi, pi] are errors. */
export function encodeFrame(m: Omit<FrameMessage, "kind">): Uint8Array {
  const count = m.values.length;
  if (count === 0 || count > MAX_NAMES) throw new ProtocolError(`values: expected 1 to ${MAX_NAMES} values, got ${count}`);
  if (!Number.isInteger(m.seq) || m.seq < 0 || m.seq >= 2 ** 32) throw new ProtocolError(`seq: expected an integer in [0, 2^32), got ${m.seq}`);
  if (!Number.isSafeInteger(m.timeUs) || m.timeUs < 0) throw new ProtocolError(`timeUs: expected integer microseconds >= 0, got ${m.timeUs}`);
  const out = new Uint8Array(frameSize(count, m.head !== null, m.gaze !== null));
  const view = new DataView(out.buffer);
  header(view, FRAME, (m.head !== null ? FLAG_HEAD : 0) | (m.gaze !== null ? FLAG_GAZE : 0), m.stream);
  view.setUint32(8, m.seq, true);
  view.setBigUint64(12, BigInt(m.timeUs), true);
  view.setUint16(20, count, true);
  let at = HEADER + FRAME_HEAD;
  for (let i = 0; i < count; i++, at += 2) {
    const v = m.values[i] as number;
    if (!(v >= 0 && v <= 1)) throw new ProtocolError(`values[${i}]: expected a value in [0, 1], got ${v}`);
    view.setUint16(at, rint(v * Q_VALUE), true);
  }
  for (const [list, what] of [[m.head, "head"], [m.gaze, "gaze"]] as const) {
    if (list === null) continue;
    for (const a of list) {
      if (!(Math.abs(a) <= Math.PI)) throw new ProtocolError(`${what}: expected angles in [-pi, pi] radians, got ${a}`);
      view.setInt16(at, rint((a / Math.PI) * Q_ANGLE), true);
      at += 2;
    }
  }
  return out;
}

export function encodeEnd(stream: number): Uint8Array {
  const out = new Uint8Array(HEADER);
  header(new DataView(out.buffer), END, 0, stream);
  return out;
}
