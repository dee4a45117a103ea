"""The library campaign's outputs: ``campaign.json`` (NaN and inf as null) and the
``campaign.md`` tables (what was tried, how many, violations, worst m_i/m_bar_i, RSS, step time
per window)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mgaxos_kinematics.tasks import TASK_NAMES

from .common import FAMILIES, HOLD_SETTLE, LONG_KINDS
from .wearer_cases import WEARER_FAMILIES
from .wearer_trajectories import WEARER_KINDS


def _jsonable(x):
    """Plain JSON values: numpy scalars and arrays converted, NaN and inf as None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def _fmt_ratio(x) -> str:
    if x is None:
        return "–"
    v = x["ratio"] if isinstance(x, dict) else x
    return f"{v:.4f}"


def _kinds_text(counts: dict) -> str:
    bad = {k: v for k, v in counts.items() if v}
    if not bad:
        return "0"
    return ", ".join(f"{v} {k}" for k, v in bad.items())


def _summary_table(meta: dict, tc: dict | None, lr: dict | None, fz: dict | None,
                   wc: dict | None = None) -> list[str]:
    """Title, run description and the one-row-per-part summary table."""
    out = []
    out.append("# MGAXOS safety and reliability campaign (library level)")
    out.append("")
    out.append(f"Seed {meta.get('seed')}; {meta.get('python')}, numpy {meta.get('numpy')}, "
               f"numba kernels {'on' if meta.get('compiled') else 'off'}; "
               f"total wall time {meta.get('wall_time_s', 0.0) / 60.0:.1f} min "
               f"({meta.get('jobs')} worker process(es) for the trajectories). "
               f"Command: `{meta.get('command')}`.")
    out.append("")
    out.append("| Part | What was tried | How many | Violations found | "
               "Worst m_i/m̄_i (scapula / position / rotation / SEW) |")
    out.append("|---|---|---|---|---|")
    if tc:
        w = tc["worst_ratio"]
        out.append(
            f"| Trajectory campaign | random straight-line and circular handle trajectories "
            f"(100-300 steps at 100 Hz) through `run_scenario` (trajectory → TPIK → servo): "
            f"random starts, into the workspace boundary, through both Fig. 4 near-singular "
            f"poses, SEW through its undefined region; random speeds 0.5-50 cm/s; bound sets "
            f"A {tc['bound_sets']['A']} / B {tc['bound_sets']['B']}; priority default "
            f"{tc['priorities']['default']} / swapped {tc['priorities']['swapped']} / "
            f"permuted {tc['priorities']['permuted']} | {tc['trajectories']:,} trajectories "
            f"({tc['shapes']['line']:,} lines, {tc['shapes']['circle']:,} circles), "
            f"{tc['steps']:,} steps | {_kinds_text(tc['violations'])} | "
            f"{' / '.join(_fmt_ratio(x) for x in w)} |")
    if wc:
        d = wc["drawn"]
        lag = d["servo_lag"]
        out.append(
            f"| Wearer campaign | a simulated wearer drives the arm in wearer mode "
            f"(admittance through the TPIK) through a lagging servo: random reaches and "
            f"holds, pushes into the workspace boundary and past the arm's reach, reaches "
            f"ending at or through the Fig. 4 near-singular poses, pushes into walls; cuff "
            f"stiffness {_kn(d['stiffness_n_per_m'])} kN/m, fitting error, sensor effects on "
            f"{d['sensor_effects']}, servo lag 0 / ≤ 10 / 10-20 ms on {lag['0']} / "
            f"{lag['up_to_10ms']} / {lag['10_to_20ms']} | {wc['cases']:,} cases, "
            f"{wc['steps']:,} steps | {_kinds_text(wc['violations'])} | "
            f"{' / '.join(_fmt_ratio(x) for x in wc['worst_ratio'])} |")
    if lr:
        c = lr["commands"]
        w = lr["worst_ratio"]
        rs = lr["rss_kib"]
        out.append(
            f"| Long run | {lr['simulated_s'] / 60:.0f} simulated min at 100 Hz of random "
            f"commands, one solver/servo/schedule: {c['moves_within']} moves within reach, "
            f"{c['moves_circle']} circles, {c['moves_out']} out of reach, "
            f"{c['moves_extreme']} extreme (valid, huge), {c['holds']} holds, "
            f"{c['garbage_steps']} garbage command steps, {c['reconfigurations']} "
            f"reconfigurations | {lr['steps']:,} steps | "
            f"{_kinds_text(lr['violations'])} (held-task drift: "
            f"{lr['violations'].get('hold_drift', 0)} in {lr['holds']['checked']} checked "
            f"holds) | {' / '.join(_fmt_ratio(x) for x in w)}; RSS "
            f"{rs['start'] / 1024:.1f} → {rs['end'] / 1024:.1f} MiB |")
    if fz:
        g = fz["groups"]
        out.append(
            f"| Generator fuzzing | random/degenerate parameters for every primitive "
            f"({g['primitive']['tried']}), random compositions ({g['trajectory']['tried']}), "
            f"mutated scenario files ({g['scenario']['tried']}), damaged YAML "
            f"({g['yaml']['tried']}); sampled at t from -1e300 to 1e300 s | "
            f"{fz['cases']:,} cases | {_kinds_text(fz['violations'])} | – |")
    out.append("")
    return out


def _kinds_section(tc: dict | None, lr: dict | None, wc: dict | None = None) -> list[str]:
    """Violations by kind, and the split of manipulability violations by joint locks."""
    kinds = list(dict.fromkeys([*LONG_KINDS, *WEARER_KINDS]))
    out = ["## Violations by kind", ""]
    out.append("| Kind | Trajectory campaign (steps / trajectories) | Wearer campaign (steps / "
               "cases) | Long run (steps) |")
    out.append("|---|---|---|---|")
    for k in kinds:
        a = (f"{tc['violations'].get(k, 0)} / {tc['trajectories_with_violations'].get(k, 0)}"
             if tc and k in tc["violations"] else "–")
        w = (f"{wc['violations'].get(k, 0)} / {wc['cases_with_violations'].get(k, 0)}"
             if wc and k in wc["violations"] else "–")
        b = str(lr["violations"].get(k, 0)) if lr and k in lr["violations"] else "–"
        out.append(f"| {k} | {a} | {w} | {b} |")
    out.append("")
    for label, part in (("trajectory campaign", tc), ("long run", lr)):
        c = (part or {}).get("manipulability_violation_causes")
        if c and (c["after_joint_lock"] or c["no_joint_lock"]):
            out.append(f"manipulability_below_bound in the {label}: "
                       f"{c['after_joint_lock']} steps right after a step in which the solver "
                       f"locked a joint at a stop, {c['no_joint_lock']} without.")
            out.append("")
    return out


def _trajectory_section(tc: dict) -> list[str]:
    """Coverage by family, where the worst ratios were found, timing."""
    out = ["## Trajectory campaign: coverage by family", "",
           "| Family | Trajectories (lines / circles) | Steps | Violations | Entered "
           "a transition region | At a bound (≤ 1.02 m̄) | Joint-limited | "
           "Velocity-scaled | SEW faded / near undefined (min(‖p‖/‖e‖, ‖l‖) < 0.01) | "
           "Near Type 2 / Type 4 | Worst m/m̄ (pos, rot, SEW) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in FAMILIES:
        f = tc["families"].get(name)
        if not f:
            continue
        cv = f["coverage"]
        wr = f["worst_ratio"]
        out.append(
            f"| {name} | {f['trajectories']} ({f['line']} / {f['circle']}) | "
            f"{f['steps']:,} | {f['violations']} | {cv['transition']} | {cv['at_bound']} |"
            f" {cv['joint_limited']} | {cv['velocity_saturated']} | {cv['sew_faded']} / "
            f"{cv['sew_near_undefined']} | {cv['near_type2']} / {cv['near_type4']} | "
            f"{_fmt_ratio(wr[1])}, {_fmt_ratio(wr[2])}, {_fmt_ratio(wr[3])} |")
    out.append("")
    out.append("Worst m_i/m̄_i, where:")
    out.append("")
    out.append("| Task | Worst ratio | Trajectory | Family | Bounds | Replay |")
    out.append("|---|---|---|---|---|---|")
    for i, name in enumerate(TASK_NAMES):
        x = tc["worst_ratio"][i]
        if x is None:
            out.append(f"| {name} | – (never armed) | | | | |")
        else:
            out.append(f"| {name} | {x['ratio']:.4f} | {x['index']} (step {x['step']}) | "
                       f"{x['family']} | {x['bound_set']} | `{x['replay']}` |")
    timing = (f"Timing: {tc['wall_time_s']:.0f} s wall for {tc['steps']:,} steps; "
              f"runner loop {tc['loop_us_per_step']:.0f} us/step, solver "
              f"{tc['solver_us_per_step'] or 0:.0f} us/step (per process).")
    return [*out, "", timing, ""]


def _kn(pair) -> str:
    lo, hi = pair
    return "–" if lo is None else f"{lo / 1e3:.1f}-{hi / 1e3:.1f}"


def _fig(x, fmt: str = "{:.3g}") -> str:
    """A figure entry ({value, index, ...}) as 'value (case i)'."""
    if x is None:
        return "–"
    return f"{fmt.format(x['value'])} (case {x['index']})"


def _wearer_section(wc: dict) -> list[str]:
    """Coverage and passivity by family, where the worst ratios were found, timing."""
    out = ["## Wearer campaign: coverage and passivity by family", "",
           "| Family | Cases | Steps | Violations | At a bound (≤ 1.02 m̄) | Reconstructing | "
           "Anti-windup held | Joint-limited | Velocity-scaled | Wall-blocked | Near Type 2 / "
           "Type 4 | Started below a bound | Min port energy [J] | Below -0.15 J | Max "
           "damping factor | Max cuff separation [mm] | Worst m/m̄ (pos, rot, SEW) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in WEARER_FAMILIES:
        f = wc["families"].get(name)
        if not f or not f["cases"]:
            continue
        cv, wr = f["coverage"], f["worst_ratio"]
        sep = f["max_cuff_separation"]
        out.append(
            f"| {name} | {f['cases']} | {f['steps']:,} | {f['violations']} | "
            f"{cv['at_bound']} | {cv['reconstructing']} | {cv['held']} | "
            f"{cv['joint_limited']} | {cv['velocity_saturated']} | {cv['wall_blocked']} | "
            f"{cv['near_type2']} / {cv['near_type4']} | {f['started_below_a_bound']} | "
            f"{_fmt_num(f['min_port_energy'])} | {f['below_energy_tolerance']} | "
            f"{_fmt_num(f['max_damping_factor'])} | "
            f"{'–' if sep is None else f'{1e3 * sep:.0f}'} | "
            f"{_fmt_ratio(wr[1])}, {_fmt_ratio(wr[2])}, {_fmt_ratio(wr[3])} |")
    pa = wc["passivity"]
    pen = wc["max_wall_penetration"]
    out += ["", "Worst m_i/m̄_i, where:", "",
            "| Task | Worst ratio | Case | Family | Bounds | Replay |",
            "|---|---|---|---|---|---|"]
    for i, name in enumerate(TASK_NAMES):
        x = wc["worst_ratio"][i]
        if x is None:
            out.append(f"| {name} | – (never armed) | | | | |")
        else:
            out.append(f"| {name} | {x['ratio']:.4f} | {x['index']} (step {x['step']}) | "
                       f"{x['family']} {x['variant']} | {x['bound_set']} | `{x['replay']}` |")
    up = wc["started_above_bounds"]
    out += ["",
            f"Passivity: lowest observed port energy {_fig(pa['min_port_energy'])} J; "
            f"{pa['cases_below_energy_tolerance']} cases below {pa['energy_tolerance']} J, "
            f"{pa['cases_below_energy_tolerance_started_below_a_bound']} of them among the "
            f"{pa['cases_started_below_a_bound']} that started with an index below its bound "
            f"(the solver's bound recovery then moves the arm, whatever the wearer does); "
            f"damping factor at its maximum in {pa['cases_damping_at_max']} cases. Wall "
            f"penetration at most {_fig(pen, '{:.2e}')} m; cuff force at most "
            f"{wc['max_cuff_force']:.1f} N (the coupling's saturation); the arm's cuffs at "
            f"most {_fig(wc['max_cuff_separation'], '{:.3f}')} m from the wearer's.", "",
            f"The {up['cases']} cases that started with every bounded index at or above its "
            f"bound: lowest port energy {_fig(up['min_port_energy'])} J, "
            f"{up['cases_below_energy_tolerance']} below {pa['energy_tolerance']} J; wall "
            f"penetration at most {_fig(up['max_wall_penetration'], '{:.2e}')} m; cuffs at "
            f"most {_fig(up['max_cuff_separation'], '{:.3f}')} m from the wearer's.", "",
            f"Timing: {wc['wall_time_s']:.0f} s wall for {wc['steps']:,} steps "
            f"({wc['wall_us_per_step']:.0f} us a step per process: wearer, controller, servo "
            f"and checks).", ""]
    return out


def _fmt_num(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def _long_run_section(lr: dict) -> list[str]:
    """RSS, holds and the step time per window of the long run."""
    rs, h = lr["rss_kib"], lr["holds"]
    out = ["## Long run", ""]
    out.append(f"Servo: {lr['servo']}. RSS at start {rs['start'] / 1024:.1f} MiB, at the "
               f"first sample {rs['after_first_sample'] / 1024:.1f} MiB, at the end "
               f"{rs['end'] / 1024:.1f} MiB (max {rs['max'] / 1024:.1f} MiB; growth after "
               f"the first sample {rs['growth_after_warmup'] / 1024:+.2f} MiB). Step time "
               f"last/first window median: {lr['slowdown_last_over_first_median']:.3f}. "
               f"Wall time {lr['wall_time_s']:.0f} s.")
    out.append("")
    out.append(f"Holds: {h['complete']} complete, {h['reachable']} reachable, "
               f"{h['reachable_and_clear']} reachable and clear of every bound, "
               f"{h['checked']} of those reached after {HOLD_SETTLE:g} s and checked for "
               f"drift ({h['not_reached']} not reached); largest held-task error in the "
               f"checked holds: "
               + ", ".join(f"{k} {v:.2e}" for k, v in h["max_error_checked"].items()
                           if v is not None)
               + f" (tolerances 1 mm, 0.1 deg); extreme-command steps refused: "
                 f"{lr['commands']['extreme_refused']} of {lr['commands']['extreme_steps']}.")
    out.append("")
    out.append("| Window | Simulated time [s] | Steps | Mean step [us] | Median [us] | "
               "p99 [us] | Max [us] | Solver mean [us] | RSS at end [MiB] |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for w in lr["windows"]:
        r_end = [s["rss_kib"] for s in rs["samples"] if s["t"] <= w["t_end"] + 1e-9]
        out.append(f"| {w['window']} | {w['t_start']:.0f}-{w['t_end']:.0f} | "
                   f"{w['steps']:,} | {w['mean_us']:.0f} | {w['median_us']:.0f} | "
                   f"{w['p99_us']:.0f} | {w['max_us']:.0f} | {w['solver_mean_us']:.0f} | "
                   f"{(r_end[-1] if r_end else rs['start']) / 1024:.1f} |")
    out.append("")
    return out


def _fuzz_section(fz: dict) -> list[str]:
    """What the generator fuzzing tried, by group."""
    rows = [f"| {g} | {s['tried']} | {s['rejected']} | {s['accepted']} |"
            for g, s in fz["groups"].items()]
    return [
        "## Generator fuzzing", "",
        "| Group | Tried | Rejected at construction or loading | Accepted and sampled |",
        "|---|---|---|---|",
        *rows, "",
        "A rejection counts as a violation when it is not a TrajectoryError / "
        "ScenarioError naming the field (unexpected_exception, "
        "error_without_field); an accepted case when a sample at some finite t is "
        "non-finite or invalid (non_finite_sample, invalid_sample, "
        "sample_exception).", "",
    ]


def _violations_section(tc: dict | None, lr: dict | None, fz: dict | None,
                        wc: dict | None = None) -> list[str]:
    """Every violation record kept (the first 40 of each part)."""
    recs = []
    if wc:
        recs += [f"- wearer case {r['index']} ({r['family']} {r['variant']}, bounds "
                 f"{r['bound_set']}, servo lag {1e3 * r['servo_lag']:.1f} ms): {r['kind']} at "
                 f"step {r['step']} ({r['steps_violating']} steps): {r['detail']} — "
                 f"`{r['replay']}`" for r in wc["violation_records"][:40]]
    if tc:
        recs += [f"- trajectory {r['index']} ({r['family']} {r['shape']}, bounds "
                 f"{r['bound_set']}, priority {r['priority']}, servo {r['servo']}): "
                 f"{r['kind']} at step {r['step']} ({r['steps_violating']} steps): "
                 f"{r['detail']} — `{r['replay']}`" for r in tc["violation_records"][:40]]
    if lr:
        recs += [f"- long run: {k} at t = {v['t']} s: {v['detail']}"
                 for k, v in lr["first"].items()]
    if fz:
        recs += [f"- fuzz case {r['case']} ({r['group']}): {r['kind']}: {r['detail']}"
                 for r in fz["violation_records"][:40]]
    return ["## Violations found", "", *(recs if recs else ["None."]), ""]


def render_markdown(result: dict) -> str:
    """The campaign.md table (what was tried, how many, violations, worst m_i/m_bar_i, RSS,
    step time per window)."""
    meta = result.get("meta", {})
    tc, lr, fz = result.get("trajectories"), result.get("long_run"), result.get("fuzz")
    wc = result.get("wearer")
    out = _summary_table(meta, tc, lr, fz, wc)
    out += _kinds_section(tc, lr, wc)
    if tc:
        out += _trajectory_section(tc)
    if wc:
        out += _wearer_section(wc)
    if lr:
        out += _long_run_section(lr)
    if fz:
        out += _fuzz_section(fz)
    out += _violations_section(tc, lr, fz, wc)
    return "\n".join(out)


def write_outputs(result: dict, out_dir) -> tuple[Path, Path]:
    """Write ``campaign.json`` (NaN/inf as null) and ``campaign.md``; return their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    clean = _jsonable(result)
    pj = d / "campaign.json"
    pj.write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    pm = d / "campaign.md"
    pm.write_text(render_markdown(clean), encoding="utf-8")
    return pj, pm

