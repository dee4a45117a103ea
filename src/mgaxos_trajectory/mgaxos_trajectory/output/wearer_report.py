"""The wearer scenarios in the report: the transparency table and each scenario's section.

:func:`transparency_table` is the table ``mgaxos-sim`` and ``python -m
mgaxos_trajectory.sim.transparency`` print and the README quotes: per wearer scenario one row
for this project's wearer mode and one for the baseline with the same wearer. Its columns:
the RMS and peak interaction force per cuff (upper arm / forearm / handle) and the RMS summed
over the three [N], the wearer-to-exoskeleton lag [ms] (">=500": at the edge of the searched
window, so at least that), the handle's path error against the
person's hand (RMS / max) [mm], the lowest port energy over the three ports [J], the lowest
m_i / m_bar_i over the bounded tasks, the steps past a joint limit, the deepest wall
penetration [mm] and the largest last-second force peak-to-peak over the cuffs [N] (the
oscillation measure). :func:`transparency_compact` is the README's form of it (one row per
scenario, each cell "this project / baseline"). Energies, ratios, penetrations and
peak-to-peaks are printed with fixed decimals, so that round-off never changes the text.
:func:`wearer_section` is a wearer scenario's part of ``index.html``.
"""

from __future__ import annotations

import html
from pathlib import Path

from ..sim.wearer_runner import LAG_WINDOW, WEARER_METRIC_FIELDS, WEARER_SUMMARY_FIELDS
from .report import _html_table, markdown_table
from .wearer_plots import WEARER_FIGURES

__all__ = [
    "COMPACT_HEADER",
    "TRANSPARENCY_HEADER",
    "transparency_compact",
    "transparency_rows",
    "transparency_table",
    "wearer_fields_markdown",
    "wearer_key_figures",
    "wearer_section",
]

TRANSPARENCY_HEADER = [
    "scenario", "controller", "RMS force upper/fore/handle [N]",
    "peak force upper/fore/handle [N]", "RMS sum [N]", "lag [ms]",
    "path error RMS/max [mm]", "min port energy [J]", "min m/m_bar", "past joint limit",
    "wall penetration [mm]", "last-second ptp [N]",
]
_CONTROLLER = {"wearer": "this project", "baseline": "baseline"}


def _g(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def _fixed(v, decimals: int = 3, scale: float = 1.0) -> str:
    """Fixed decimals (round-off-sized values print as 0, never as -0.000 or 4.4e-08)."""
    if v is None:
        return "-"
    text = f"{scale * v:.{decimals}f}"
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def _three(values) -> str:
    return " / ".join(_g(v) for v in values)


def _lag(v) -> str:
    """The lag [ms]; at the edge of the searched window it is only a lower bound."""
    if v is None:
        return "-"
    edge = abs(v) >= LAG_WINDOW - 1e-9
    return (">=" if v > 0 else "<=") + f"{1e3 * v:.0f}" if edge else f"{1e3 * v:.0f}"


def _min(values) -> float | None:
    vals = [v for v in values if v is not None]
    return min(vals) if vals else None


def _label(name: str) -> str:
    return name[len("wearer_"):] if name.startswith("wearer_") else name


def transparency_rows(summary: dict) -> list[list[str]]:
    """The rows of one wearer scenario's summary (this project's, then the baseline's)."""
    rows = []
    for key in ("wearer", "baseline"):
        m = summary.get(key)
        if m is None:
            continue
        c = _cells(m)
        rows.append([_label(summary["scenario"]), _CONTROLLER[key],
                     _three(m["rms_force"]), _three(m["peak_force"]), c["sum"], c["lag"],
                     f"{c['path_rms']} / {_g(1e3 * m['path_error_max'])}", c["energy"],
                     c["ratio"], str(m["steps_past_joint_limit"]), c["penetration"],
                     c["ptp"]])
    return rows


def _cells(m: dict) -> dict[str, str]:
    """The formatted values of one controller's metrics (shared by both tables)."""
    return {
        "sum": _g(m["rms_force_sum"]),
        "lag": _lag(m["lag_s"]),
        "path_rms": _g(1e3 * m["path_error_rms"]),
        "energy": _fixed(min(m["port_energy_min"])),
        "ratio": _fixed(_min(m["min_manipulability_ratio"])),
        "penetration": _fixed(m["wall_penetration_max"], 3, 1e3),
        "ptp": _fixed(max(m["last_second_force_ptp"]), 2),
    }


COMPACT_HEADER = [
    "scenario", "RMS force upper arm [N]", "forearm [N]", "handle [N]", "sum [N]",
    "lag [ms]", "path error RMS [mm]", "min port energy [J]", "min m/m_bar",
    "wall penetration [mm]", "last-second ptp [N]",
]


def transparency_compact(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    """The README's form of the table: one row per scenario, each cell "this project /
    baseline" (scenarios run with the baseline only)."""
    rows = []
    for s in summaries:
        a, b = s.get("wearer"), s.get("baseline")
        if a is None or b is None:
            continue
        ca, cb = _cells(a), _cells(b)
        pair = lambda x, y: f"{x} / {y}"  # noqa: E731
        rows.append([_label(s["scenario"])]
                    + [pair(_g(x), _g(y)) for x, y in zip(a["rms_force"], b["rms_force"],
                                                          strict=True)]
                    + [pair(ca[k], cb[k]) for k in ("sum", "lag", "path_rms", "energy",
                                                     "ratio", "penetration", "ptp")])
    return COMPACT_HEADER, rows


def transparency_table(summaries: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the transparency table over the wearer scenarios' summaries."""
    rows = []
    for s in summaries:
        rows += transparency_rows(s)
    return TRANSPARENCY_HEADER, rows


def wearer_key_figures(s: dict) -> list[tuple[str, str]]:
    """(what, value) rows of a wearer scenario's set-up."""
    noise, bias = s["sensor_noise_std"], s["sensor_bias_max"]
    return [
        ("simulated", f"{s['steps']} steps of {1e3 * s['dt']:g} ms ({s['duration_s']:g} s); "
                      f"intention {s['intention']} ({s['intention_duration_s']:g} s)"),
        ("cuff stiffness upper arm / forearm / handle",
         " / ".join(f"{k:g}" for k in s["coupling_stiffness"]) + " N/m"),
        ("fitting error scapula / upper arm / forearm / hand",
         " / ".join(f"{1e3 * e:g}" for e in s["length_error"]) + " mm"),
        ("sensors: noise std, largest bias, lag",
         f"{noise[0]:g} N, {noise[1]:g} N m; {bias[0]:g} N, {bias[1]:g} N m; "
         f"{1e3 * s['sensor_time_constant']:g} ms"),
        ("servo lag (told the solver)", f"{1e3 * s['servo_time_constant']:g} ms "
                                        f"({1e3 * s['solver_servo_time_constant']:g} ms)"),
        ("fixtures", ", ".join(s["fixtures"]) or "none"),
    ]


def wearer_fields_markdown() -> str:
    """The tables of a wearer summary.json's fields (docs/results.md holds a copy, tested)."""
    top = markdown_table(["field", "unit", "meaning"],
                         [[f"`{k}`", u, m] for k, (u, m) in WEARER_SUMMARY_FIELDS.items()])
    metrics = markdown_table(["field", "unit", "meaning"],
                             [[f"`{k}`", u, m] for k, (u, m) in WEARER_METRIC_FIELDS.items()])
    return top + "\n\nThe metrics of each controller (`wearer`, `baseline`):\n\n" + metrics


def wearer_section(folder: Path, s: dict) -> str:
    """A wearer scenario's section of ``index.html``."""
    e = html.escape
    name = folder.name
    parts = [f'<h2 id="{e(name)}">Wearer scenario {e(s["scenario"])}</h2>',
             f"<p>{e(s.get('description', ''))}</p>",
             _html_table(["", "value"], wearer_key_figures(s)),
             "<h3>Transparency (this project beside the baseline, same wearer)</h3>",
             _html_table(*(TRANSPARENCY_HEADER, transparency_rows(s)))]
    for fname, caption in WEARER_FIGURES.items():
        if (folder / fname).is_file():
            src = f"{name}/{fname}"
            parts.append(f'<figure><a href="{e(src)}"><img src="{e(src)}" alt="{e(caption)}">'
                         f"</a><figcaption><code>{e(src)}</code>: {e(caption)}</figcaption>"
                         "</figure>")
    files = [f for f in ("log.csv", "log_baseline.csv", "columns.txt", "summary.json")
             if (folder / f).exists()]
    parts.append("<p>Files: " + ", ".join(
        f'<a href="{e(name)}/{e(f)}"><code>{e(f)}</code></a>' for f in files) + "</p>")
    return "\n".join(parts)


def wearer_fields_html() -> str:
    """The wearer summary fields as HTML tables (the end of index.html)."""
    return (_html_table(["field", "unit", "meaning"],
                        [[k, u, m] for k, (u, m) in WEARER_SUMMARY_FIELDS.items()])
            + "<p>The metrics of each controller:</p>"
            + _html_table(["field", "unit", "meaning"],
                          [[k, u, m] for k, (u, m) in WEARER_METRIC_FIELDS.items()]))
