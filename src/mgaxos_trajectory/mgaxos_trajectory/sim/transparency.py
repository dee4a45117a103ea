"""The transparency benchmark: the wearer scenarios through both controllers, one table.

    python -m mgaxos_trajectory.sim.transparency [--out DIR] [--scenario NAME|PATH ...]
        [--config-dir DIR] [--no-plots] [--quiet]

runs every ``config/wearer_*.yaml`` (or the named ones) with this project's wearer mode and
with the baseline (one handle sensor, a 6-D admittance, one damped pseudo-inverse of the
8-joint Jacobian: what a generic admittance controller does), the same simulated wearer in
both runs, and prints the transparency table
(:func:`mgaxos_trajectory.output.wearer_report.transparency_table`). With ``--out`` it also
writes each scenario's folder (logs, figures, summary.json) and ``DIR/index.html``, as
``mgaxos-sim`` does. The baseline runs here whatever the file's ``baseline`` says;
``mgaxos-sim`` runs it where the file asks (every shipped file does). Exit status: 0; 2 for
a bad scenario or command line; 1 if an output could not be written.

:func:`run_and_write_wearer` is the one function both commands write a wearer scenario's
results with.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..output.report import text_table
from ..output.wearer_files import write_wearer_csv
from ..output.wearer_plots import plot_wearer
from ..output.wearer_report import transparency_table
from ..wearer_scenario import WearerScenario
from .wearer_runner import run_wearer, wearer_summary

__all__ = ["main", "print_table", "run_and_write_wearer", "run_wearer_scenario"]


def _say(quiet: bool, *args) -> None:
    if not quiet:
        print(*args, flush=True)


def run_wearer_scenario(scenario: WearerScenario, *, baseline: bool | None = None,
                        steps: int | None = None) -> tuple[dict, dict]:
    """Run one wearer scenario: this project's wearer mode and (``baseline``: default the
    file's ``baseline``) the baseline. Returns (logs by controller name, summary)."""
    run_base = scenario.baseline if baseline is None else baseline
    logs = {"wearer": run_wearer(scenario, "wearer", steps=steps)}
    if run_base:
        logs["baseline"] = run_wearer(scenario, "baseline", steps=steps)
    return logs, wearer_summary(scenario, logs)


def run_and_write_wearer(scenario: WearerScenario, out_dir: Path | None, *,
                         plots: bool = True, baseline: bool | None = None,
                         quiet: bool = False) -> dict:
    """Run one wearer scenario and (``out_dir`` not None) write ``out_dir/<name>/``: log.csv
    (this project's), log_baseline.csv, columns.txt, summary.json and the figures. Returns
    the summary.

    Raises:
        OSError: if a file cannot be written.
    """
    from ..output.files import write_summary

    _say(quiet, f"== wearer scenario {scenario.name}: {scenario.description}")
    logs, summary = run_wearer_scenario(scenario, baseline=baseline)
    for name, log in logs.items():
        m = summary[name]
        _say(quiet, f"   {name}: {log.n} steps of {scenario.dt * 1e3:g} ms in "
                    f"{log.wall_time_s:.2f} s wall time; RMS force "
                    + " / ".join(f"{v:.3g}" for v in m["rms_force"])
                    + f" N (sum {m['rms_force_sum']:.3g} N)")
    if out_dir is None:
        return summary
    folder = Path(out_dir) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    written = [write_wearer_csv(logs["wearer"], folder / "log.csv"), folder / "columns.txt"]
    if "baseline" in logs:
        # the same columns: columns.txt describes both files
        written.append(write_wearer_csv(logs["baseline"], folder / "log_baseline.csv"))
    if plots:
        written += plot_wearer(logs, folder)
    summary["output_time_s"] = time.perf_counter() - t0
    written.append(write_summary(summary, folder / "summary.json"))
    for p in written:
        _say(quiet, f"   wrote {p}")
    return summary


def print_table(summaries: list[dict], file=None) -> None:
    """Print the transparency table of ``summaries`` (wearer summaries)."""
    if not summaries:
        return
    print("== transparency (this project's wearer mode beside the baseline, same wearer):",
          file=file or sys.stdout)
    print("\n".join("   " + line for line in
                    text_table(*transparency_table(summaries)).splitlines()),
          file=file or sys.stdout, flush=True)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mgaxos_trajectory.sim.transparency",
        description="Run the wearer scenarios with this project's wearer mode and with the "
                    "baseline admittance controller (same simulated wearer) and print the "
                    "transparency table.")
    p.add_argument("--out", default=None,
                   help="also write each scenario's logs, figures and summary.json and "
                        "index.html into this directory")
    p.add_argument("--scenario", action="append", default=None,
                   help="a wearer scenario name (wearer_free_reaching or free_reaching) or "
                        "the path of its YAML file; repeatable (default: every "
                        "config/wearer_*.yaml)")
    p.add_argument("--config-dir", default=None, help="directory of the scenario files")
    p.add_argument("--no-plots", action="store_true", help="with --out: no PNG figures")
    p.add_argument("--quiet", action="store_true", help="print the table only")
    return p


def main(argv: list[str] | None = None) -> int:
    from ..output.report import write_index
    from ..scenario import ScenarioError
    from ..wearer_scenario import available_wearer_scenarios, load_wearer_scenario
    from .simulate import OutputDirError, check_out_dir, find_config_dir

    args = _parser().parse_args(argv)
    try:
        config = find_config_dir(args.config_dir)
        names = args.scenario or available_wearer_scenarios(config)
        if not names:
            raise ScenarioError(f"no wearer_*.yaml in {config}")
        scenarios = [load_wearer_scenario(n, config) for n in names]
        out = None if args.out is None else Path(args.out)
        if out is not None:
            check_out_dir(out, [sc.name for sc in scenarios])
    except (ScenarioError, OutputDirError) as exc:
        print(f"transparency: error: {exc}", file=sys.stderr)
        return 2
    summaries = []
    try:
        for sc in scenarios:
            summaries.append(run_and_write_wearer(sc, out, plots=not args.no_plots,
                                                  baseline=True, quiet=args.quiet))
        if out is not None:
            _say(args.quiet, f"   wrote {write_index(out)}")
    except (OSError, ValueError) as exc:
        print(f"transparency: error writing the outputs: {exc}", file=sys.stderr)
        return 1
    print_table(summaries)
    return 0


if __name__ == "__main__":
    sys.exit(main())
