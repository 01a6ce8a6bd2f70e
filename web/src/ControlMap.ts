/**
 * Control names -> actuator activations, the table of `shiwa.runtime.controls.CONTROL_MAP`
 * exported with the rig: every control is a linear map onto actuators; the contributions are
 * summed, then each actuator is clipped to [0, 1].
 */
export class ControlMap {
  readonly actuators: readonly string[];
  readonly names: readonly string[];
  private readonly table: Map<string, { index: Int32Array; coefficient: Float64Array }>;
  /** actuator activations of the last `resolve`, by actuator index (reused, no allocation) */
  readonly activations: Float64Array;
  /** the table rows in the order of `names` (the per-frame path reads them by index) */
  private readonly rows: Array<{ index: Int32Array; coefficient: Float64Array }>;
  private readonly position: Map<string, number>;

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
    this.rows = this.names.map((n) => this.table.get(n) as { index: Int32Array; coefficient: Float64Array });
    this.position = new Map(this.names.map((n, i) => [n, i]));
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

  /** The position of a control in `names` (and in a values array), or -1. */
  indexOf(name: string): number {
    return this.position.get(name) ?? -1;
  }

  /** A values array (aligned with `names`) for the known names of `controls` (allocates). */
  valuesOf(controls: Readonly<Record<string, number>>): Float64Array {
    const values = new Float64Array(this.names.length);
    for (const [name, v] of Object.entries(controls)) {
      const i = this.indexOf(name);
      if (i >= 0) values[i] = v;
    }
    return values;
  }

  /**
   * The per-frame path: `values[j]` is the value of control `names[j]`. Sums the linear maps,
   * clips each actuator to [0, 1]; fills and returns `activations`. Allocates nothing.
   */
  resolveValues(values: Float64Array): Float64Array {
    const act = this.activations;
    act.fill(0);
    const n = Math.min(values.length, this.rows.length);
    for (let j = 0; j < n; j++) {
      const value = values[j] as number;
      if (value === 0) continue;
      const r = this.rows[j] as { index: Int32Array; coefficient: Float64Array };
      for (let k = 0; k < r.index.length; k++) {
        const i = r.index[k] as number;
        act[i] = (act[i] as number) + value * (r.coefficient[k] as number);
      }
    }
    for (let i = 0; i < act.length; i++) act[i] = Math.min(Math.max(act[i] as number, 0), 1);
    return act;
  }

  /** `resolveValues` for a record of control values (unknown names ignored; allocates). */
  resolve(controls: Readonly<Record<string, number>>): Float64Array {
    return this.resolveValues(this.valuesOf(controls));
  }

  /** The last resolve as actuator -> activation (allocates: not for the per-frame path). */
  toRecord(): Record<string, number> {
    return Object.fromEntries(this.actuators.map((a, i) => [a, this.activations[i] as number]));
  }
}
