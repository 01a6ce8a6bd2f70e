/** One sampled frame of a performance, written in place by `Performance.sampleInto`. */
export interface PerformanceFrame {
  /** control name -> value; keys fixed for a given performance (values reset each sample) */
  controls: Record<string, number>;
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
  /** control names the performance may set (the keys of its frames' `controls`) */
  readonly controlNames: readonly string[];
  /** names it carried that the rig does not know (reported, then ignored) */
  readonly unknownNames: readonly string[];
  /** writes the frame at `time` seconds into `out` (allocation-free) */
  sampleInto(time: number, out: PerformanceFrame): void;
  /** a frame object with the right keys, for `sampleInto` */
  createFrame(): PerformanceFrame;
}
