/** One sampled frame of a performance, written in place by `Performance.sampleInto`. */
export interface PerformanceFrame {
  /** the value of each of the performance's `controlNames`, in that order */
  controls: Float64Array;
  /** n_s / n_t: one value for all regions, region name -> value, or null (the rig's own) */
  nS: number | Record<string, number> | null;
  nT: number | Record<string, number> | null;
  /** yaw, pitch, roll radians (written into this array), or null */
  head: [number, number, number] | null;
}

/** Something that plays over time: a shiwa timeline or a captured performance. */
export interface Performance {
  readonly label: string;
  readonly duration: number;
  /** control names the performance sets (the order of its frames' `controls`) */
  readonly controlNames: readonly string[];
  /** names it carried that the rig does not know (reported, then ignored) */
  readonly unknownNames: readonly string[];
  /** writes the frame at `time` seconds into `out` (allocation-free) */
  sampleInto(time: number, out: PerformanceFrame): void;
  /** a frame object with the right keys, for `sampleInto` */
  createFrame(): PerformanceFrame;
}
