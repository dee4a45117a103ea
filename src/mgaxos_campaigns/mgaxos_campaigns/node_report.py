"""The node campaign's report: violations, ``node_campaign.json`` and ``node_campaign.md``."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .node_cases import _NotSet


@dataclass
class Violation:
    """One violation found: the case, what went wrong, and how to reproduce it."""

    case: str
    what: str
    detail: str = ""
    reproducer: str = ""

    def as_dict(self) -> dict[str, str]:
        return {"case": self.case, "what": self.what, "detail": self.detail,
                "reproducer": self.reproducer}


def _fmt(x, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "n/a"
    return f"{x:.{digits}f}{unit}"


def _load(meta: dict, which: str) -> str:
    la = meta.get(f"load_average_{which}")
    try:
        return f"{float(la[0]):.2f}"
    except (TypeError, ValueError, IndexError):
        return "?"


def render_markdown(report: dict[str, Any]) -> str:
    """The Markdown report: the table of cases, the latency/rate table, the violations."""
    meta = report.get("meta", {})
    lines = [
        "# Node-level reliability campaign (issue 6)",
        "",
        f"{meta.get('date', '')}: ROS 2 {meta.get('ros_distro', '?')}, "
        f"{meta.get('rmw', '?')} on loopback (domain {meta.get('domain_id', '?')}), "
        f"Python {meta.get('python', '?')}, numpy {meta.get('numpy', '?')}, "
        f"numba {'yes' if meta.get('numba') else 'no'}, {meta.get('cpus', '?')} CPUs "
        f"(1-min load average {_load(meta, 'start')} at the start, {_load(meta, 'end')} at "
        "the end); "
        f"timed-phase budget {meta.get('duration_s', '?')} s, wall time "
        f"{_fmt(meta.get('wall_time_s'), ' s', 0)}.",
        "",
        "| case | what was tried | how many | violations | figures |",
        "| --- | --- | --- | --- | --- |",
    ]
    for case in report.get("cases", []):
        cells = [case.get("name", ""), case.get("tried", ""), str(case.get("count", "")),
                 str(len(case.get("violations", []))), case.get("figures", "")]
        lines.append("| " + " | ".join(c.replace("|", "\\|").replace("\n", " ")
                                        for c in cells) + " |")
    perf = report.get("performance", [])
    if perf:
        lines += [
            "",
            "Latency (command-in -> velocity-out) and rate, median / p99:",
            "",
            "| TPIK `rate_hz` | achieved rate [Hz] | period [ms] | latency e2e [ms] "
            "| latency in node [ms] | solve time [ms] | samples |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for p in perf:
            r, e, n, s = p["rate"], p["latency_e2e_ms"], p["latency_in_node_ms"], p["solve_ms"]
            lines.append(
                f"| {p['rate_hz']:g} | {_fmt(r.get('rate_hz'), '', 1)} | "
                f"{_fmt(r['period_ms'].get('median'), '', 3)} / "
                f"{_fmt(r['period_ms'].get('p99'), '', 3)} | "
                f"{_fmt(e.get('median'), '', 3)} / {_fmt(e.get('p99'), '', 3)} | "
                f"{_fmt(n.get('median'), '', 3)} / {_fmt(n.get('p99'), '', 3)} | "
                f"{_fmt(s.get('median'), '', 3)} / {_fmt(s.get('p99'), '', 3)} | "
                f"{e.get('n', 0)} |")
    violations = [v for c in report.get("cases", []) for v in c.get("violations", [])]
    lines += ["", f"Violations: {len(violations)}."]
    for v in violations:
        lines.append(f"- **{v['case']}**: {v['what']}"
                     + (f" ({v['detail']})" if v.get("detail") else "")
                     + (f". Reproducer: {v['reproducer']}" if v.get("reproducer") else ""))
    notes = report.get("notes", [])
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else str(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, _NotSet):
        return "NOT_SET"
    return x


def write_report(out_dir, report: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``node_campaign.json`` and ``node_campaign.md`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, mpath = out / "node_campaign.json", out / "node_campaign.md"
    jpath.write_text(json.dumps(_jsonable(report), indent=2, allow_nan=False) + "\n")
    mpath.write_text(render_markdown(report))
    return jpath, mpath


def _has_numba() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True
