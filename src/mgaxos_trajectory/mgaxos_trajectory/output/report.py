"""The report of a run: ``DIR/index.html``, every scenario of ``DIR`` on one page.

For each ``DIR/<scenario>/summary.json`` (sorted by name): the key figures (from the summary,
units stated), the comparison with the paper and the table of readings where the scenario has
them, every figure with its caption, and links to the raw files; a wearer scenario's summary
(``kind: wearer``) gets its section from :mod:`.wearer_report`, and the page then opens with
the transparency table of all of them. At the end, the meaning and unit of every
``summary.json`` field (:data:`mgaxos_trajectory.sim.runner.SUMMARY_FIELDS`, and the wearer
ones).

The table helpers (:func:`comparison_table`, :func:`text_table`, :func:`markdown_table`) are
shared with ``mgaxos-sim``'s console output and the documentation.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from ..sim.runner import SUMMARY_FIELDS
from .plots import SCENARIO_FIGURES, VARIANT_FIGURES

__all__ = [
    "comparison_table",
    "key_figures",
    "markdown_table",
    "readings_table",
    "summary_fields_markdown",
    "text_table",
    "write_index",
]


def _t(v) -> str:
    return "never" if v is None else f"{v:.2f} s"


def _deg(v, digits: int = 3) -> str:
    return "-" if v is None else f"{math.degrees(v):.{digits}g} deg"


def _mm(v) -> str:
    return "-" if v is None else f"{1e3 * v:.3g} mm"


def _ratio(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _per_task(values, fmt, bounds=None) -> str:
    parts = []
    for i, v in enumerate(values):
        if bounds is not None and bounds[i] <= 0.0:
            parts.append(f"m{i + 1} no bound")
        else:
            parts.append(f"m{i + 1} {fmt(v)}")
    return ", ".join(parts)


COMPARISON_HEADER = [
    "reading", "task 3 at its bound", "task 2 at its bound", "task 3 in its transition region",
    "max rotation error", "max y deviation", "min m3/m3_bar", "min m2/m2_bar",
]


def comparison_table(pc: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a ``paper_comparison`` summary entry, as text."""
    rows = []
    for r in pc["rows"]:
        if r["reading"] == "paper":
            rem = r.get("remarks", {})
            rows.append([
                f"paper (Section {pc.get('section', '?')})",
                "never" if r["t3_s"] is None else f"~{r['t3_s']:g} s",
                "never" if r["t2_s"] is None else f"~{r['t2_s']:g} s",
                rem.get("task3_transition", "-"),
                rem.get("max_rotation_error", "-"),
                rem.get("max_y_deviation", "-"),
                "-", "-",
            ])
            continue
        tr = r["task3_transition_s"]
        rows.append([
            r["reading"], _t(r["t3_s"]), _t(r["t2_s"]),
            "never" if tr is None else ("from the start" if tr == 0.0 else f"from {tr:.2f} s"),
            _deg(r["max_rotation_error"]), _mm(r["max_y_deviation"]),
            _ratio(r["min_m3_ratio"]), _ratio(r["min_m2_ratio"]),
        ])
    return COMPARISON_HEADER, rows


def readings_table(summary: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the variants (other readings) of a summary, the chosen one first."""
    header = ["reading", "task 2 at its bound", "task 3 at its bound", "min m2/m2_bar",
              "min m3/m3_bar", "max position error", "max rotation error"]
    rows = []
    for name, s in [("chosen", summary), *[(v["name"], v) for v in summary.get("variants", [])]]:
        if "error" in s:
            rows.append([name, f"not run: {s['error']}", "", "", "", "", ""])
            continue
        bt, mr = s["bound_reached_time"], s["min_manipulability_ratio"]
        rows.append([name, _t(bt[1]), _t(bt[2]), _ratio(mr[1]), _ratio(mr[2]),
                     _mm(s["max_position_error"]), _deg(s["max_rotation_error"])])
    return header, rows


def key_figures(s: dict) -> list[tuple[str, str]]:
    """(what, value) rows of the headline figures of one scenario's summary."""
    bounds = s["manipulability_bounds"]
    xyz = s.get("max_position_error_xyz") or [None, None, None]
    return [
        ("simulated", f"{s['steps']} steps of {1e3 * s['dt']:g} ms ({s['duration_s']:g} s)"),
        ("wall time of the control loop",
         f"{s['wall_time_s']:.2f} s ({s['wall_time_per_step_us']:.0f} us/step, solver "
         f"{s['solver_time_per_step_us']:.0f} us/step)"),
        (f"m_i at its bound (m_i <= {s['bound_tolerance']:g} m_bar_i)",
         _per_task(s["bound_reached_time"], _t, bounds)),
        ("m_i in its transition region from",
         _per_task(s["transition_entered_time"], _t, bounds)),
        ("min m_i / m_bar_i", _per_task(s["min_manipulability_ratio"], _ratio, bounds)),
        ("max handle position error",
         f"{_mm(s['max_position_error'])} (x {_mm(xyz[0])}, y {_mm(xyz[1])}, z {_mm(xyz[2])})"),
        ("max rotation error", _deg(s["max_rotation_error"])),
        ("max SEW angle error / deviation from the start",
         f"{_deg(s['max_sew_error'])} / {_deg(s['max_sew_deviation'])}"),
        ("max joint speed", f"{s['max_joint_speed']:.3f} rad/s"),
        ("steps joint-limited / velocity-scaled / refused",
         f"{s['joint_limited_steps']} / {s['velocity_scaled_steps']} / {s['rejected_steps']}"),
        ("all values finite", "yes" if s["all_finite"] else "NO"),
    ]


def text_table(header: list[str], rows: list[list[str]]) -> str:
    """A plain-text table (columns padded), for the console."""
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows, strict=True)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths,  # noqa: E731
                                                                        strict=True)).rstrip()
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    esc = lambda c: str(c).replace("|", "\\|")  # noqa: E731
    out = ["| " + " | ".join(map(esc, header)) + " |", "|" + " --- |" * len(header)]
    out += ["| " + " | ".join(map(esc, r)) + " |" for r in rows]
    return "\n".join(out)


def summary_fields_markdown() -> str:
    """The table of every ``summary.json`` field (docs/results.md holds a copy, tested)."""
    rows = [[f"`{k}`", u, m] for k, (u, m) in SUMMARY_FIELDS.items()]
    return markdown_table(["field", "unit", "meaning"], rows)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    e = html.escape
    head = "".join(f"<th>{e(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


_CSS = """
body { font-family: sans-serif; max-width: 960px; margin: 1em auto; padding: 0 1em;
       line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left;
         vertical-align: top; }
th { background: #eee; }
figure { margin: 1em 0 2em; }
img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.92em; color: #333; }
"""


def _scenario_section(folder: Path, s: dict) -> str:
    e = html.escape
    name = folder.name
    parts = [f'<h2 id="{e(name)}">Scenario {e(s["scenario"])}</h2>',
             f"<p>{e(s.get('description', ''))}</p>",
             _html_table(["", "value"], key_figures(s))]
    pc = s.get("paper_comparison")
    if pc:
        parts.append("<h3>Beside the paper</h3>")
        parts.append(_html_table(*comparison_table(pc)))
    if s.get("variants"):
        parts.append("<h3>Other readings of the paper</h3>")
        parts.append(_html_table(*readings_table(s)))
        parts.append("<ul>" + "".join(
            f"<li><b>{e(v['name'])}</b>: {e(v.get('description', ''))}</li>"
            for v in s["variants"]) + "</ul>")
    for fname, caption in {**SCENARIO_FIGURES, **VARIANT_FIGURES}.items():
        if (folder / fname).is_file():
            src = f"{name}/{fname}"
            parts.append(f'<figure><a href="{e(src)}"><img src="{e(src)}" alt="{e(caption)}">'
                         f"</a><figcaption><code>{e(src)}</code>: {e(caption)}</figcaption>"
                         "</figure>")
    files = [f for f in ("log.csv", "columns.txt", "summary.json", "bag")
             if (folder / f).exists()]
    parts.append("<p>Files: " + ", ".join(
        f'<a href="{e(name)}/{e(f)}"><code>{e(f)}</code></a>' for f in files) + "</p>")
    return "\n".join(parts)


def write_index(out_dir: Path) -> Path:
    """Write ``out_dir/index.html`` from every ``out_dir/*/summary.json``; returns its path.

    Raises:
        OSError: if it cannot be written; ValueError for an unreadable summary.json.
    """
    from .wearer_report import (  # imported here: it imports this module's helpers
        transparency_table,
        wearer_fields_html,
        wearer_section,
    )

    out_dir = Path(out_dir)
    sections, toc, wearer = [], [], []
    for sj in sorted(out_dir.glob("*/summary.json")):
        s = json.loads(sj.read_text(encoding="utf-8"))
        if s.get("kind") == "wearer":
            wearer.append(s)
            sections.append(wearer_section(sj.parent, s))
        else:
            sections.append(_scenario_section(sj.parent, s))
        toc.append(f'<a href="#{html.escape(sj.parent.name)}">{html.escape(s["scenario"])}</a>')
    fields = _html_table(["field", "unit", "meaning"],
                         [[k, u, m] for k, (u, m) in SUMMARY_FIELDS.items()])
    overview = ""
    if wearer:
        overview = ("<h2 id=\"transparency\">Transparency: the wearer scenarios</h2>\n"
                    "<p>This project's wearer mode beside the baseline (one handle sensor, a "
                    "6-D admittance, one damped pseudo-inverse), the same simulated wearer "
                    "in the same runs.</p>\n" + _html_table(*transparency_table(wearer)))
        fields += ("\n<h2 id=\"wearer-fields\">The fields of a wearer scenario's "
                   "summary.json</h2>\n" + wearer_fields_html())
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>MGAXOS simulation results</title><style>{_CSS}</style></head><body>\n"
        "<h1>MGAXOS simulation results (paper Section VII; the wearer scenarios)</h1>\n"
        f"<p>Scenarios: {' | '.join(toc) or 'none'}. How to read them: README.md, "
        "section Results, and docs/results.md.</p>\n"
        + overview + "\n".join(sections)
        + "\n<h2 id=\"fields\">The fields of summary.json</h2>\n" + fields
        + "\n</body></html>\n"
    )
    path = out_dir / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
