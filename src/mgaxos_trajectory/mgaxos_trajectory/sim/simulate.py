"""``mgaxos-sim``: run the paper's Section VII simulations and the wearer scenarios without ROS
and write the results.

    python -m mgaxos_trajectory.sim.simulate --scenario {A,B,wearer_...,all} --out DIR
        [--config-dir DIR] [--no-bag] [--no-plots] [--no-variants] [--quiet]

For each scenario it writes ``DIR/<scenario>/`` (see :mod:`mgaxos_trajectory.output.files` for
the files; a wearer scenario's: :mod:`mgaxos_trajectory.output.wearer_files`), then
``DIR/index.html`` (:mod:`mgaxos_trajectory.output.report`), prints where everything is and,
when wearer scenarios ran, the transparency table
(:mod:`mgaxos_trajectory.sim.transparency`). ``--scenario`` takes a name (``A`` for
``scenario_A.yaml``, ``wearer_free_reaching`` for ``wearer_free_reaching.yaml``), ``all``
(every ``scenario_*.yaml``, then every ``wearer_*.yaml``) or the path of a scenario file
(anything with a path separator or ending in .yaml/.yml is a path; a file with a ``wearer``
section is a wearer scenario). Exit status: 0 on success; 2 for a
bad scenario or command line, including an ``--out`` that is a file, cannot be created or is
not writable (checked before anything runs); 1 if an output could not be written (then it
says which, and not where the results are).

The scenario files are looked up in, first match wins: ``--config-dir``; the environment
variable ``MGAXOS_CONFIG_DIR``; the repository's ``config/`` when running from a source
checkout (editable install); ``<sys.prefix>/share/mgaxos_trajectory/config`` (pip install);
the ament share directory of mgaxos_trajectory (colcon install).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..output.files import (
    BagError,
    plot_all,
    plot_paper_comparison,
    plot_variants,
    write_bag,
    write_csv,
    write_summary,
)
from ..output.report import comparison_table, text_table, write_index
from ..scenario import ScenarioError, available_scenarios, load_scenario
from ..wearer_scenario import PREFIX as WEARER_PREFIX
from ..wearer_scenario import (
    WearerScenario,
    available_wearer_scenarios,
    is_wearer_file,
    load_wearer_scenario,
)
from .runner import BOUND_TOLERANCE, run_scenario, summarize
from .transparency import print_table, run_and_write_wearer

__all__ = [
    "OutputDirError",
    "check_out_dir",
    "find_config_dir",
    "main",
    "paper_comparison",
    "run_and_write",
]

ENV_CONFIG_DIR = "MGAXOS_CONFIG_DIR"


def _has_scenarios(d: Path) -> bool:
    return d.is_dir() and (any(d.glob("scenario_*.yaml"))
                           or any(d.glob(f"{WEARER_PREFIX}*.yaml")))


def find_config_dir(explicit: str | os.PathLike | None = None) -> Path:
    """The directory of the scenario files (see the module docstring for the order).

    Raises:
        ScenarioError: if an explicit or environment directory does not exist, or if no
            candidate holds scenario files.
    """
    if explicit is not None:
        d = Path(explicit)
        if not d.is_dir():
            raise ScenarioError(f"--config-dir {d}: not a directory")
        return d
    env = os.environ.get(ENV_CONFIG_DIR)
    if env:
        d = Path(env)
        if not d.is_dir():
            raise ScenarioError(f"{ENV_CONFIG_DIR}={env}: not a directory")
        return d
    candidates = []
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "src" / "mgaxos_trajectory").is_dir():  # source checkout
            candidates.append(parent / "config")
            break
    candidates.append(Path(sys.prefix) / "share" / "mgaxos_trajectory" / "config")
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("mgaxos_trajectory")) / "config")
    except Exception:
        pass
    for d in candidates:
        if _has_scenarios(d):
            return d
    raise ScenarioError(
        "no scenario directory found (tried: " + ", ".join(str(c) for c in candidates)
        + f"); use --config-dir or set {ENV_CONFIG_DIR}"
    )


def _say(quiet: bool, *args) -> None:
    if not quiet:
        print(*args, flush=True)


class OutputDirError(ValueError):
    """The output directory cannot hold the results (named in the message)."""


#: The summary fields copied into each variant's row of ``summary["variants"]``.
VARIANT_FIELDS = (
    "bound_reached_time", "transition_entered_time", "min_manipulability_ratio",
    "max_position_error", "max_position_error_xyz", "max_rotation_error", "max_sew_error",
    "max_sew_deviation", "joint_limited_steps", "start_q_deg",
)


def _comparison_row(reading: str, description: str, s: dict) -> dict:
    return {
        "reading": reading,
        "description": description,
        "t3_s": s["bound_reached_time"][2],
        "t2_s": s["bound_reached_time"][1],
        "task3_transition_s": s["transition_entered_time"][2],
        "max_rotation_error": s["max_rotation_error"],
        "max_y_deviation": s["max_position_error_xyz"][1],
        "min_m2_ratio": s["min_manipulability_ratio"][1],
        "min_m3_ratio": s["min_manipulability_ratio"][2],
    }


def paper_comparison(scenario, summary: dict) -> dict:
    """The ``paper_comparison`` entry: the paper's row (its numbers and remarks), the chosen
    reading and each variant of ``paper.compare`` (from ``summary["variants"]``)."""
    paper = scenario.paper
    times = paper.get("bound_reached_time") or [None] * 4
    rows = [{"reading": "paper", "t3_s": times[2], "t2_s": times[1],
             "remarks": dict(paper.get("remarks", {}))},
            _comparison_row("chosen", scenario.description, summary)]
    by_name = {v["name"]: v for v in summary.get("variants", [])}
    for name in paper.get("compare", []):
        v = by_name.get(name)
        if v is not None and "error" not in v:
            rows.append(_comparison_row(name, v["description"], v))
    return {"section": paper.get("section", ""), "rows": rows}


def run_and_write(
    scenario,
    out_dir: Path,
    *,
    plots: bool = True,
    bag: bool = True,
    variants: bool = True,
    quiet: bool = False,
) -> dict:
    """Run one scenario (and its variants) and write ``out_dir/<name>/``; return the summary.

    Raises:
        ScenarioError: if the scenario cannot be started (e.g. unreachable start targets).
        BagError: if the bag cannot be written.
        OSError: if a file cannot be written.
    """
    folder = Path(out_dir) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    _say(quiet, f"== scenario {scenario.name}: {scenario.description}")
    log = run_scenario(scenario)
    summary = summarize(log)
    _say(
        quiet,
        f"   {log.n} steps of {scenario.solver.dt * 1e3:g} ms in {log.wall_time_s:.3f} s wall "
        f"time ({summary['wall_time_per_step_us']:.0f} us/step, solver "
        f"{summary['solver_time_per_step_us']:.0f} us/step)",
    )
    fmt = lambda v: "never" if v is None else f"{v:.2f} s"  # noqa: E731
    _say(
        quiet,
        f"   bound reached (m_i <= {BOUND_TOLERANCE:g} m_bar_i): "
        + ", ".join(f"m{i + 1} {fmt(v)}" for i, v in enumerate(summary["bound_reached_time"])),
    )
    variant_logs = []
    if variants and scenario.variants:
        rows = []
        for v in scenario.variants:
            vs = scenario.variant(v["name"])
            try:
                vlog = run_scenario(vs)
            except ScenarioError as exc:
                rows.append({"name": v["name"], "description": vs.description,
                             "error": str(exc)})
                _say(quiet, f"   variant {v['name']}: not run ({exc})")
                continue
            vsum = summarize(vlog)
            variant_logs.append((v["name"], vlog))
            rows.append({"name": v["name"], "description": vs.description,
                         **{k: vsum[k] for k in VARIANT_FIELDS}})
            _say(
                quiet,
                f"   variant {v['name']}: bound reached "
                + ", ".join(f"m{i + 1} {fmt(t)}" for i, t in
                            enumerate(vsum["bound_reached_time"])),
            )
        summary["variants"] = rows
        if scenario.paper is not None:
            summary["paper_comparison"] = paper_comparison(scenario, summary)
            _say(quiet, f"   beside the paper (Section {scenario.paper.get('section', '?')}):")
            _say(quiet, "\n".join("     " + line for line in
                                  text_table(*comparison_table(summary["paper_comparison"]))
                                  .splitlines()))
    t0 = time.perf_counter()
    written = [write_csv(log, folder / "log.csv"), folder / "columns.txt"]
    if plots:
        written += plot_all(log, folder, summary)
        if variant_logs:
            written.append(plot_variants(log, variant_logs, folder / "variants.png"))
            compare = set((scenario.paper or {}).get("compare", []))
            compared = [(n, lg) for n, lg in variant_logs if n in compare]
            if compared:
                written.append(plot_paper_comparison(log, compared, scenario.paper,
                                                     folder / "paper_comparison.png"))
    if bag:
        written.append(write_bag(log, folder))
    summary["output_time_s"] = time.perf_counter() - t0
    written.append(write_summary(summary, folder / "summary.json"))
    for p in written:
        _say(quiet, f"   wrote {p}")
    return summary


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mgaxos-sim",
        description="Run the MGAXOS paper simulations (Section VII) in-process, without ROS. "
                    "Writes OUT/<scenario>/ (CSV log, figures, summary.json, ROS 2 bag) and "
                    "OUT/index.html (all of it on one page).",
    )
    p.add_argument("--scenario", default="all",
                   help="a scenario name (A, B, ...: config/scenario_<NAME>.yaml; "
                        "wearer_free_reaching, ...: config/wearer_*.yaml), the path of a "
                        "scenario YAML file, or 'all' (default: every scenario, then every "
                        "wearer scenario)")
    p.add_argument("--out", default="results",
                   help="output directory, created if missing (default: results)")
    p.add_argument("--config-dir", default=None,
                   help=f"directory of the scenario YAML files (default: ${ENV_CONFIG_DIR}, "
                        "the source checkout's config/, or the installed share directory)")
    p.add_argument("--no-bag", action="store_true", help="do not write the ROS 2 bag")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--no-variants", action="store_true",
                   help="do not run the scenarios' alternative readings")
    p.add_argument("--quiet", action="store_true", help="print only errors")
    return p


def _is_path(arg: str) -> bool:
    """Whether ``--scenario`` names a file rather than a scenario."""
    seps = [s for s in (os.sep, os.altsep) if s]
    return arg.endswith((".yaml", ".yml")) or any(s in arg for s in seps)


def _load(arg: str, config_dir_opt: str | None) -> list:
    if _is_path(arg):
        p = Path(arg)
        if not p.is_file():
            raise ScenarioError(
                f"--scenario {arg}: no such file (give the path of a scenario YAML file, or a "
                "scenario name such as A)"
            )
        if p.suffix not in (".yaml", ".yml"):
            raise ScenarioError(f"--scenario {arg}: a scenario file must end in .yaml or .yml")
        return [load_wearer_scenario(p) if is_wearer_file(p) else load_scenario(p)]
    config_dir = find_config_dir(config_dir_opt)
    if arg == "all":
        names = available_scenarios(config_dir)
        wearer = available_wearer_scenarios(config_dir)
        if not names and not wearer:
            raise ScenarioError(f"no scenario_*.yaml or {WEARER_PREFIX}*.yaml in {config_dir}")
        return ([load_scenario(n, config_dir) for n in names]
                + [load_wearer_scenario(n, config_dir) for n in wearer])
    if arg.startswith(WEARER_PREFIX):
        return [load_wearer_scenario(arg, config_dir)]
    return [load_scenario(arg, config_dir)]


def check_out_dir(out: Path, names: list[str]) -> None:
    """Create ``out`` if needed and check that it and each ``out/<name>`` can take files.

    Raises:
        OutputDirError: naming the path and the problem.
    """
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(
            f"--out {out}: cannot create the directory ({exc.strerror or exc})"
        ) from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputDirError(f"--out {out}: the directory is not writable")
    for name in names:
        sub = out / name
        if sub.exists() and not sub.is_dir():
            raise OutputDirError(
                f"{sub}: exists and is not a directory (scenario {name}'s results go there)"
            )
        if sub.is_dir() and not os.access(sub, os.W_OK | os.X_OK):
            raise OutputDirError(f"{sub}: the directory is not writable")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    try:
        scenarios = _load(args.scenario, args.config_dir)
        check_out_dir(out, [sc.name for sc in scenarios])
    except (ScenarioError, OutputDirError) as exc:
        print(f"mgaxos-sim: error: {exc}", file=sys.stderr)
        return 2
    failed, wearer = [], []
    for sc in scenarios:
        try:
            if isinstance(sc, WearerScenario):
                wearer.append(run_and_write_wearer(sc, out, plots=not args.no_plots,
                                                   quiet=args.quiet))
                continue
            run_and_write(
                sc, out, plots=not args.no_plots, bag=not args.no_bag,
                variants=not args.no_variants, quiet=args.quiet,
            )
        except ScenarioError as exc:
            print(f"mgaxos-sim: error: {exc}", file=sys.stderr)
            return 2
        except (BagError, OSError) as exc:
            print(f"mgaxos-sim: error writing the outputs of {sc.name}: {exc}", file=sys.stderr)
            failed.append(sc.name)
    try:
        index = write_index(out)
    except (OSError, ValueError) as exc:
        print(f"mgaxos-sim: error writing {out / 'index.html'}: {exc}", file=sys.stderr)
        failed.append("index.html")
    else:
        _say(args.quiet, f"   wrote {index}")
    if not args.quiet:
        print_table(wearer)
    if failed:
        print(f"mgaxos-sim: the results in {out} are incomplete (failed: {', '.join(failed)})",
              file=sys.stderr)
        return 1
    _say(args.quiet, f"== results are in {out.resolve()}; open {index.resolve()} to see them "
                     "all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
