"""The README and docs/ against the code: structure, links, figures, tables, stale claims."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mgaxos_trajectory.output.plots import SCENARIO_FIGURES, VARIANT_FIGURES
from mgaxos_trajectory.output.report import (
    comparison_table,
    markdown_table,
    readings_table,
    summary_fields_markdown,
)

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "docs").glob("*.md")}
#: Written by the teleoperation work alongside this one; linked from the README already.
OTHERS_DOCS = {"docs/teleop.md"}


def _headings(text: str, level: int) -> list[str]:
    return re.findall(rf"^{'#' * level} (.+)$", text, re.MULTILINE)


def _anchor(heading: str) -> str:
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def test_readme_is_short_with_a_table_of_contents_in_the_readers_order():
    assert len(README.splitlines()) <= 250
    sections = _headings(README, 2)
    toc = re.findall(r"^- \[(.+?)\]\(#([\w-]+)\)$", README, re.MULTILINE)
    assert [t for t, _ in toc] == [s for s in sections if s != "Contents"]
    assert all(_anchor(t) == a for t, a in toc)
    order = ["Quick start", "Results and how to read them", "ROS 2 usage", "The method"]
    assert [sections.index(s) for s in order] == sorted(sections.index(s) for s in order)
    # one figure before the quick start
    assert README.index("![") < README.index("## Quick start")


def test_readme_figures_are_the_ones_the_main_job_writes():
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert images
    names = set(SCENARIO_FIGURES) | set(VARIANT_FIGURES)
    scenarios = {p.stem[len("scenario_"):] for p in (ROOT / "config").glob("scenario_*.yaml")}
    for img in images:
        parts = img.split("/")
        if parts[0] == "docs":  # a committed screenshot (the operator console), not a result
            assert len(parts) == 2 and (ROOT / img).is_file(), img
            continue
        assert len(parts) == 3 and parts[0] == "results", img
        assert parts[1] in scenarios and parts[2] in names, img


@pytest.mark.parametrize("name", ["README.md", *sorted(DOCS)])
def test_relative_links_resolve(name):
    path = ROOT / name if name == "README.md" else ROOT / "docs" / name
    text = path.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)#]+)(?:#[\w-]*)?\)", text):
        if "://" in target or target.startswith("results/"):
            continue
        resolved = (path.parent / target).resolve()
        if str(resolved.relative_to(ROOT.resolve())) in OTHERS_DOCS:
            continue
        assert resolved.exists(), (name, target)


def test_no_stale_claims():
    text = README + "".join(DOCS.values())
    assert "30 s scenario" not in text and "0.7 s of wall time" not in text
    assert "~30 s" not in text
    assert "shared/paper" not in text
    for cfg in (ROOT / "config").glob("*.yaml"):
        body = cfg.read_text(encoding="utf-8")
        assert "shared/paper" not in body and "ERRATA" not in body, cfg.name
        for ref in re.findall(r"\b(docs/[\w.-]+\.md)", body):
            assert (ROOT / ref).is_file(), (cfg.name, ref)


def test_license_matches_the_packages():
    licenses = {ET.parse(p).getroot().findtext("license").strip()
                for p in (ROOT / "src").glob("*/package.xml")}
    assert licenses == {"Apache-2.0"}
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text


def test_summary_fields_in_the_docs_are_the_code_s():
    block = re.search(r"<!-- summary-fields:begin -->\n(.*?)\n<!-- summary-fields:end -->",
                      DOCS["results.md"], re.DOTALL)
    assert block and block.group(1) == summary_fields_markdown()


@pytest.mark.slow
def test_scenario_b_tables_in_the_docs_are_a_run_s(tmp_path):
    """The comparison with the paper and the readings, as a fresh run of B writes them."""
    from mgaxos_trajectory.scenario import load_scenario
    from mgaxos_trajectory.sim.simulate import run_and_write

    s = run_and_write(load_scenario("B", ROOT / "config"), tmp_path, plots=False, bag=False,
                      quiet=True)
    comparison = markdown_table(*comparison_table(s["paper_comparison"]))
    assert comparison in DOCS["scenario-b.md"]
    assert comparison in README
    assert markdown_table(*readings_table(s)) in DOCS["scenario-b.md"]


def _console_scripts() -> dict[str, set[str]]:
    """package -> the console scripts its setup.py declares."""
    out = {}
    for setup in (ROOT / "src").glob("*/setup.py"):
        out[setup.parent.name] = set(re.findall(r"'([\w-]+) = [\w.]+:\w+'", setup.read_text()))
    return out


def test_commands_name_modules_scripts_and_launch_files_that_exist():
    """Every ``python -m mgaxos_...``, ``.venv/bin/<script>``, ``ros2 run`` and ``ros2 launch``
    of this project in the README and docs/ names something that is there, so the moves of
    modules between packages (issue 27) cannot leave a command behind."""
    import importlib.util

    text = README + "".join(DOCS.values())
    scripts = _console_scripts()
    modules = set(re.findall(r"python3? -m (mgaxos_\w+(?:\.\w+)*)", text))
    assert {"mgaxos_campaigns.ros.node_campaign", "mgaxos_campaigns.ros.cycle_profile",
            "mgaxos_kinematics.dds"} <= modules
    for module in sorted(modules):
        try:
            spec = importlib.util.find_spec(module)
        except ModuleNotFoundError:  # a parent package is missing
            spec = None
        assert spec is not None and spec.origin, f"a command runs {module}, which does not exist"
        assert 'if __name__ == "__main__":' in Path(spec.origin).read_text(), module
    for script in sorted(set(re.findall(r"\.venv/bin/([\w-]+)", text)) - {"python"}):
        assert any(script in s for s in scripts.values()), script
    for package, exe in sorted(set(re.findall(r"ros2 run (mgaxos_\w+) ([\w-]+)", text))):
        assert exe in scripts[package], (package, exe)
    for package, launch in sorted(set(re.findall(r"ros2 launch (mgaxos_\w+) ([\w.]+)", text))):
        assert (ROOT / "src" / package / "launch" / launch).is_file(), (package, launch)
