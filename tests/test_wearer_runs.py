"""The wearer scenarios run in process (sim/wearer_runner.py): the issue's acceptance
properties measured on short runs of the shipped files, the outputs, mgaxos-sim and the
transparency benchmark.

Acceptance (issue 23, Done when), each against both controllers where the issue compares:

* free reaching: this project's RMS interaction force below the baseline's at the upper-arm
  and forearm cuffs and summed over the three, at most 1.1x at the handle; no step below 0.98
  of a manipulability bound, none past a joint limit;
* boundary: m_i never below 0.98 of its bound while the wearer pushes past it;
* wall: the handle stays out of the wall (penetration below WALL_PENETRATION) under a push of
  the 30 N class, and moves away within 2 periods once the push turns into a pull;
* stiff coupling (10 kN/m, 20 ms servo lag): no sustained oscillation (last-second force
  peak-to-peak below OSCILLATION_PTP) and every port's energy above ENERGY_TOLERANCE;
* a wearer who holds still leaves the arm still.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest
import test_wearer
import yaml

from mgaxos_trajectory.output.report import markdown_table
from mgaxos_trajectory.output.wearer_files import WEARER_CSV_COLUMNS
from mgaxos_trajectory.output.wearer_plots import WEARER_FIGURES
from mgaxos_trajectory.output.wearer_report import (
    transparency_compact,
    transparency_table,
    wearer_fields_markdown,
)
from mgaxos_trajectory.sim import transparency
from mgaxos_trajectory.sim.simulate import main
from mgaxos_trajectory.sim.wearer_runner import (
    ENERGY_TOLERANCE,
    WEARER_METRIC_FIELDS,
    WEARER_SUMMARY_FIELDS,
    run_wearer,
    summarize_wearer,
)
from mgaxos_trajectory.wearer_scenario import (
    available_wearer_scenarios,
    load_wearer_scenario,
    parse_wearer_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
#: The largest wall penetration accepted under the sustained push [m] (a 10 ms servo lag;
#: tests/test_wearer.py: 0.1 mm ideal, 1 mm at 20 ms).
WALL_PENETRATION = 1e-3
#: Largest last-second peak-to-peak of a cuff force that is not an oscillation [N].
OSCILLATION_PTP = 1.0
#: Free reaching's first reach, its hold and the second reach [s] (the fast runs).
SHORT = 3.0


def scenario(name: str):
    return load_wearer_scenario(name, CONFIG)


def runs(name: str, seconds: float | None = None, controllers=("wearer", "baseline")):
    sc = scenario(name)
    steps = None if seconds is None else round(seconds / sc.dt)
    logs = {c: run_wearer(sc, c, steps=steps) for c in controllers}
    return logs, {c: summarize_wearer(log) for c, log in logs.items()}


@pytest.fixture(scope="module")
def free_short():
    return runs("wearer_free_reaching", SHORT)


def _assert_lighter_than_the_baseline(ours: dict, base: dict) -> None:
    a, b = ours["rms_force"], base["rms_force"]
    assert a[0] < b[0] and a[1] < b[1], (a, b)  # upper-arm and forearm cuffs
    assert ours["rms_force_sum"] < base["rms_force_sum"]
    assert a[2] <= 1.1 * b[2], (a, b)  # the handle
    assert all(r is None or r >= 0.98 for r in ours["min_manipulability_ratio"])
    assert ours["steps_past_joint_limit"] == 0 and base["steps_past_joint_limit"] == 0


def test_free_reaching_is_lighter_to_wear_than_the_baseline(free_short):
    logs, s = free_short
    _assert_lighter_than_the_baseline(s["wearer"], s["baseline"])
    assert s["wearer"]["rejected_steps"] == s["baseline"]["rejected_steps"] == 0
    # the person moved: these are not forces of an arm at rest
    assert np.linalg.norm(logs["wearer"].hand[-1] - logs["wearer"].hand[0]) > 0.1


@pytest.mark.slow
def test_free_reaching_whole_run_is_lighter_to_wear_than_the_baseline():
    _, s = runs("wearer_free_reaching")
    _assert_lighter_than_the_baseline(s["wearer"], s["baseline"])


def test_free_reaching_with_a_fitting_error_and_sensor_noise():
    _, s = runs("wearer_free_reaching_fitted", SHORT)
    _assert_lighter_than_the_baseline(s["wearer"], s["baseline"])


def test_boundary_reach_holds_every_bound_while_the_wearer_pushes_past():
    _, s = runs("wearer_boundary_reach")
    ours, base = s["wearer"], s["baseline"]
    assert min(r for r in ours["min_manipulability_ratio"] if r is not None) >= 0.98
    assert ours["min_manipulability_ratio"][1] < 1.1  # m2 did come to its bound
    assert ours["held_steps"][1] > 100  # and was held there while pushed
    assert ours["steps_past_joint_limit"] == base["steps_past_joint_limit"] == 0
    # the baseline guards no bound: it goes past m2's (the case is a real test)
    assert base["min_manipulability_ratio"][1] < 0.98


def test_wall_push_stays_out_of_the_wall_and_releases_at_once():
    logs, s = runs("wearer_wall_push", controllers=("wearer",))
    m = s["wearer"]
    log = logs["wearer"]
    assert m["wall_push_force_mean"] > 20.0  # a sustained push of the 30 N class
    assert np.nanmin(log.wall_distance) < 1e-3  # it did reach the wall
    assert m["wall_penetration_max"] < WALL_PENETRATION
    assert m["wall_release_delay_s"] is not None
    assert m["wall_release_delay_s"] <= 2 * log.dt + 1e-12
    assert m["steps_past_joint_limit"] == 0


def test_stiff_coupling_through_a_lagging_servo_stays_passive_and_still():
    assert ENERGY_TOLERANCE == test_wearer.ENERGY_TOLERANCE
    sc = scenario("wearer_stiff_coupling")
    assert sc.base.servo.time_constant == 0.02
    _, s = runs("wearer_stiff_coupling")
    ours, base = s["wearer"], s["baseline"]
    assert max(ours["last_second_force_ptp"]) < OSCILLATION_PTP
    assert min(ours["port_energy_min"]) >= ENERGY_TOLERANCE
    # the case is hard: the baseline oscillates against the wearer and gives energy
    assert max(base["last_second_force_ptp"]) > 20.0
    assert min(base["port_energy_min"]) < -1.0


@pytest.mark.parametrize("controller", ["wearer", "baseline"])
def test_a_wearer_who_holds_still_leaves_the_arm_still(controller):
    data = yaml.safe_load((CONFIG / "wearer_free_reaching.yaml").read_text())
    data["wearer"]["intention"] = {"segments": [{"type": "hold", "duration": 1.0}]}
    log = run_wearer(parse_wearer_scenario(data, "hold.yaml"), controller, steps=100)
    assert np.abs(log.q - log.q[0]).max() < 1e-9
    assert np.abs(log.true_wrench).max() < 1e-9 and np.abs(log.qd_cmd).max() < 1e-9


def test_the_log_has_a_row_per_step_and_the_summary_its_documented_fields(free_short):
    logs, s = free_short
    for log in logs.values():
        n = log.n
        assert n == round(SHORT / log.dt) and log.t[1] - log.t[0] == pytest.approx(log.dt)
        for name in ("q", "q_meas", "qd_cmd", "hand", "intended", "handle", "m",
                     "port_power", "port_energy", "held", "task_force", "input_force"):
            assert getattr(log, name).shape[0] == n, name
        assert log.true_wrench.shape == log.meas_wrench.shape == (n, 3, 6)
        assert np.isnan(log.wall_distance).all()  # no wall in this scene
    for m in s.values():
        assert set(m) == set(WEARER_METRIC_FIELDS)
    assert s["baseline"]["damping_factor_max"] is None
    assert np.isnan(logs["baseline"].task_force).all()


def _short_config(tmp: Path, names: dict[str, float]) -> Path:
    d = tmp / "config"
    d.mkdir(parents=True, exist_ok=True)
    for name, duration in names.items():
        data = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())
        data["duration"] = duration
        (d / f"{name}.yaml").write_text(yaml.safe_dump(data))
    return d


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """mgaxos-sim on a config of two shortened wearer scenarios: --scenario all without the
    figures, then the one with a wall again with them (drawing is most of the cost)."""
    tmp = tmp_path_factory.mktemp("wearer_sim")
    config = _short_config(tmp, {"wearer_wall_push": 1.3, "wearer_stiff_coupling": 0.4})
    out = tmp / "results"
    common = ["--out", str(out), "--config-dir", str(config), "--quiet"]
    assert main(["--scenario", "all", "--no-plots", *common]) == 0
    assert main(["--scenario", "wearer_wall_push", *common]) == 0
    return out


def test_mgaxos_sim_writes_each_wearer_scenario_s_folder(written):
    for name in ("wearer_wall_push", "wearer_stiff_coupling"):
        folder = written / name
        for f in ("log.csv", "log_baseline.csv", "columns.txt", "summary.json"):
            assert (folder / f).is_file() and (folder / f).stat().st_size > 0, f
        figures = {p.name for p in folder.glob("*.png")}
        assert figures == (set() if "stiff" in name else set(WEARER_FIGURES))
        header = (folder / "log.csv").read_text().splitlines()[0].split(",")
        assert header == [c[0] for c in WEARER_CSV_COLUMNS]
        rows = np.loadtxt(folder / "log_baseline.csv", delimiter=",", skiprows=1)
        assert rows.shape[1] == len(WEARER_CSV_COLUMNS)
        s = json.loads((folder / "summary.json").read_text())
        assert set(s) == set(WEARER_SUMMARY_FIELDS)
        assert s["kind"] == "wearer" and s["controllers"] == ["wearer", "baseline"]
        assert set(s["wearer"]) == set(s["baseline"]) == set(WEARER_METRIC_FIELDS)


def test_index_html_has_the_transparency_table_and_every_wearer_figure(written):
    page = (written / "index.html").read_text(encoding="utf-8")
    assert "Transparency: the wearer scenarios" in page
    assert page.count("<td>this project</td>") == 2 * 2  # overview + each section
    for name in ("wearer_wall_push", "wearer_stiff_coupling"):
        assert f"Wearer scenario {name}</h2>" in page
        for fig in (written / name).glob("*.png"):
            assert f'src="{name}/{fig.name}"' in page
    for key in WEARER_METRIC_FIELDS:
        assert f"<td>{key}</td>" in page


def test_mgaxos_sim_one_by_name_or_path_prints_the_table(tmp_path, capsys):
    config = _short_config(tmp_path, {"wearer_stiff_coupling": 0.2})
    out = tmp_path / "o"
    assert main(["--scenario", "wearer_stiff_coupling", "--config-dir", str(config),
                 "--out", str(out), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "== transparency" in printed and "stiff_coupling  this project" in printed
    assert not list((out / "wearer_stiff_coupling").glob("*.png"))
    assert main(["--scenario", str(config / "wearer_stiff_coupling.yaml"), "--out",
                 str(out), "--no-plots", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    bad = yaml.safe_load((config / "wearer_stiff_coupling.yaml").read_text())
    bad["fixtures"] = [{"type": "wall", "point": [0, 0, 0], "normal": [0, 0, 0]}]
    (config / "wearer_stiff_coupling.yaml").write_text(yaml.safe_dump(bad))
    assert main(["--scenario", "wearer_stiff_coupling", "--config-dir", str(config),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "wearer_stiff_coupling.yaml: fixtures[0].normal must be" in err
    assert "Traceback" not in err and err.count("\n") == 1


def test_the_benchmark_prints_the_table_and_writes_only_with_out(tmp_path, capsys,
                                                                  monkeypatch):
    config = _short_config(tmp_path, {"wearer_stiff_coupling": 0.2})
    monkeypatch.chdir(tmp_path)
    assert transparency.main(["--config-dir", str(config), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("== transparency") and "stiff_coupling  baseline" in printed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config"]
    out = tmp_path / "bench"
    assert transparency.main(["--config-dir", str(config), "--out", str(out), "--quiet",
                              "--scenario", "stiff_coupling", "--no-plots"]) == 0
    assert (out / "wearer_stiff_coupling" / "summary.json").is_file()
    assert (out / "index.html").is_file()
    assert transparency.main(["--config-dir", str(config), "--scenario", "nope"]) == 2


def test_the_wearer_summary_fields_in_the_docs_are_the_code_s():
    docs = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- wearer-summary-fields:begin -->\n(.*?)\n"
                      r"<!-- wearer-summary-fields:end -->", docs, re.DOTALL)
    assert block and block.group(1) == wearer_fields_markdown()


def test_the_readme_s_wearer_figures_are_ones_the_main_job_writes():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\((results/wearer_[^)]+)\)", readme)
    assert links
    names = set(available_wearer_scenarios(CONFIG))
    for link in links:
        _, folder, fname = link.split("/")
        assert folder in names and fname in WEARER_FIGURES, link


@pytest.mark.slow
def test_the_transparency_tables_in_the_docs_are_a_run_s():
    """The README's table and docs/results.md's, as the shipped wearer scenarios give them
    today (the command they name: bash scripts/simulate.sh, or python -m
    mgaxos_trajectory.sim.transparency)."""
    summaries = [transparency.run_wearer_scenario(load_wearer_scenario(n, CONFIG),
                                                  baseline=True)[1]
                 for n in available_wearer_scenarios(CONFIG)]
    table = markdown_table(*transparency_compact(summaries))
    assert table in (ROOT / "README.md").read_text(encoding="utf-8")
    full = markdown_table(*transparency_table(summaries))
    assert full in (ROOT / "docs" / "results.md").read_text(encoding="utf-8")


def test_a_shortened_copy_of_a_shipped_file_is_a_valid_scenario():
    data = copy.deepcopy(yaml.safe_load((CONFIG / "wearer_hand_to_mouth.yaml").read_text()))
    data["duration"] = 0.05
    sc = parse_wearer_scenario(data, "short.yaml")
    assert sc.steps == 5
