/**
 * Control names -> actuator activations, the table of `shiwa.face.controls.CONTROL_MAP`
 * exported with the rig: every control is a linear map onto actuators; the contributions are
 * summed, then each actuator is clipped to [0, 1].
 */
export class ControlMap {
  readonly actuators: readonly string[];
  readonly names: readonly string[];
  private readonly table: Map<string, { index: Int32Array; coefficient: Float64Array }>;
  /** actuator activations of the last `resolve`, by actuator index (reused, no allocation) */
  readonly activations: Float64Array;
  /** the controls object `resolve` last read, with its known names and their table rows:
   * looked up once per object, so resolving a frame allocates nothing (no for-in) */
  private bound: object | null = null;
  private boundNames: string[] = [];
  private boundRows: Array<{ index: Int32Array; coefficient: Float64Array }> = [];

  constructor(actuators: readonly string[], table: Readonly<Record<string, Readonly<Record<string, number>>>>) {
    this.actuators = actuators;
    const position = new Map(actuators.map((a, i) => [a, i]));
    this.table = new Map();
    for (const name of Object.keys(table)) {
      const row = table[name] ?? {};
      const entries = Object.entries(row).filter(([a]) => position.has(a));
      this.table.set(name, {
        index: Int32Array.from(entries.map(([a]) => position.get(a) ?? 0)),
        coefficient: Float64Array.from(entries.map(([, c]) => c)),
      });
    }
    // An actuator name is always accepted as a control of itself.
    for (const [a, i] of position) {
      if (!this.table.has(a)) this.table.set(a, { index: Int32Array.of(i), coefficient: Float64Array.of(1) });
    }
    this.names = [...this.table.keys()];
    this.activations = new Float64Array(actuators.length);
  }

  has(name: string): boolean {
    return this.table.has(name);
  }

  /** The actuators a control moves, with their coefficients. */
  row(name: string): Array<[string, number]> {
    const r = this.table.get(name);
    if (r === undefined) return [];
    return Array.from(r.index, (i, k) => [this.actuators[i] ?? "", r.coefficient[k] ?? 0]);
  }

  /**
   * Sum the controls' linear maps, clip to [0, 1]; fills and returns `activations`.
   * Unknown names are ignored here (the panel and the file parsers report them). The names of
   * a controls object are read once; after adding names to the same object call `unbind()`.
   */
  resolve(controls: Readonly<Record<string, number>>): Float64Array {
    if (controls !== this.bound) this.bind(controls);
    const act = this.activations;
    act.fill(0);
    const names = this.boundNames;
    for (let j = 0; j < names.length; j++) {
      const value = controls[names[j] as string];
      if (value === undefined || value === 0) continue;
      const r = this.boundRows[j] as { index: Int32Array; coefficient: Float64Array };
      for (let k = 0; k < r.index.length; k++) {
        const i = r.index[k] as number;
        act[i] = (act[i] as number) + value * (r.coefficient[k] as number);
      }
    }
    for (let i = 0; i < act.length; i++) act[i] = Math.min(Math.max(act[i] as number, 0), 1);
    return act;
  }

  /** Forget the names read from the last controls object (it gained or lost names). */
  unbind(): void {
    this.bound = null;
  }

  /** The last `resolve` as actuator -> activation (allocates: not for the per-frame path). */
  toRecord(): Record<string, number> {
    return Object.fromEntries(this.actuators.map((a, i) => [a, this.activations[i] as number]));
  }

  private bind(controls: Readonly<Record<string, number>>): void {
    this.boundNames = Object.keys(controls).filter((n) => this.table.has(n));
    this.boundRows = this.boundNames.map((n) => this.table.get(n) as { index: Int32Array; coefficient: Float64Array });
    this.bound = controls;
  }
}
