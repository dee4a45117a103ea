"""Outputs of the runner and the mgaxos-sim CLI: files, summary contract, CSV, ROS 2 bag.

Shortened copies of the shipped scenarios (a few seconds of simulated time) are used: the
file formats do not depend on the run length.
"""

from __future__ import annotations

import copy
import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from mgaxos_kinematics.dh import JOINT_NAMES
from mgaxos_trajectory.output import files as outputs
from mgaxos_trajectory.output import plots
from mgaxos_trajectory.output.files import CSV_COLUMNS, find_msg_dir
from mgaxos_trajectory.output.plots import SCENARIO_FIGURES
from mgaxos_trajectory.sim.runner import SUMMARY_FIELDS
from mgaxos_trajectory.sim.simulate import find_config_dir, main, run_and_write

CONFIG = Path(__file__).resolve().parents[1] / "config"
SUMMARY_KEYS = {
    "steps", "wall_time_s", "bound_reached_time", "min_manipulability_ratio",
    "max_joint_speed", "max_position_error", "max_rotation_error", "max_sew_error",
    "max_sew_deviation",
}
PLOTS = tuple(SCENARIO_FIGURES)
REQUIRED_COLUMNS = (
    ["t"] + [f"q{i}" for i in range(1, 9)] + [f"qd{i}" for i in range(1, 9)]
    + ["px", "py", "pz", "px_cmd", "py_cmd", "pz_cmd", "rot_err", "phi", "xi"]
    + [f"m{i}" for i in range(1, 5)] + [f"recon{i}" for i in range(1, 5)]
    + ["phi_cmd", "xi_cmd", "w1", "w2", "w3", "w4", "vscale"]
    + ["ex", "ey", "ez", "phi_err", "xi_err"]
)


def _short_config(tmp: Path, durations: dict[str, float], keep_variants: bool = True) -> Path:
    d = tmp / "config"
    d.mkdir(parents=True, exist_ok=True)
    for name, duration in durations.items():
        raw = copy.deepcopy(yaml.safe_load((CONFIG / f"scenario_{name}.yaml").read_text()))
        raw["duration"] = duration
        if not keep_variants:
            raw.pop("variants", None)
            raw.pop("paper", None)  # its compare list names variants
        (d / f"scenario_{name}.yaml").write_text(yaml.safe_dump(raw))
    return d


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The CLI run into one folder on shortened A (2 s, without figures: drawing them is most
    of the cost and the same code as B's) and B (1.5 s, with its variants, every output)."""
    tmp = tmp_path_factory.mktemp("sim")
    config = _short_config(tmp, {"A": 2.0, "B": 1.5})
    out = tmp / "results"
    common = ["--out", str(out), "--config-dir", str(config), "--quiet"]
    assert main(["--scenario", "A", "--no-plots", *common]) == 0
    assert main(["--scenario", "B", *common]) == 0
    return out


@pytest.mark.parametrize("name", ["A", "B"])
def test_folder_contents(written, name):
    folder = written / name
    for f in ("log.csv", "columns.txt", "summary.json"):
        assert (folder / f).is_file() and (folder / f).stat().st_size > 0, f
    if name == "A":  # --no-plots
        assert not list(folder.glob("*.png"))
    for f in PLOTS if name == "B" else ():
        assert (folder / f).is_file() and (folder / f).stat().st_size > 0, f
        assert (folder / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (folder / "bag" / "metadata.yaml").is_file()
    assert ((folder / "variants.png").is_file()) == (name == "B")
    assert ((folder / "paper_comparison.png").is_file()) == (name == "B")


def test_pngs_decode_at_the_readme_width(written):
    import matplotlib.image as mpimg

    pngs = sorted((written / "B").glob("*.png"))
    assert len(pngs) == len(PLOTS) + 2
    for png in pngs:
        img = mpimg.imread(png)
        assert img.ndim == 3 and img.shape[2] in (3, 4), png.name
        assert img.shape[1] == round(plots.WIDTH_IN * plots.DPI) == 880, png.name
        assert 200 <= img.shape[0] <= 1000, png.name  # the stick figure: as tall as its views
        assert img[..., :3].std() > 0.05, png.name  # not blank


def test_index_html_shows_every_figure_and_the_tables(written):
    from html.parser import HTMLParser

    page = (written / "index.html").read_text(encoding="utf-8")

    class Images(HTMLParser):
        def __init__(self):
            super().__init__()
            self.srcs: list[str] = []

        def handle_starttag(self, tag, attrs):
            if tag == "img":
                self.srcs.append(dict(attrs)["src"])

    parser = Images()
    parser.feed(page)
    pngs = sorted(str(p.relative_to(written)) for p in written.glob("*/*.png"))
    assert sorted(parser.srcs) == pngs and len(pngs) == len(PLOTS) + 2  # B's
    for name in ("A", "B"):
        assert f"Scenario {name}</h2>" in page
    # B's comparison with the paper, its readings, every summary field explained
    assert "Beside the paper" in page and "type3-pose-own-phi" in page
    assert "paper (Section VII-B)" in page
    for key in SUMMARY_FIELDS:
        assert f"<td>{key}</td>" in page


def test_every_summary_field_is_documented(written):
    for name in ("A", "B"):
        s = json.loads((written / name / "summary.json").read_text())
        assert set(s) <= set(SUMMARY_FIELDS), set(s) - set(SUMMARY_FIELDS)
    conditional = {"variants", "paper_comparison"}
    assert set(SUMMARY_FIELDS) - conditional <= set(s)
    assert conditional <= set(s)  # B has both
    for unit, meaning in SUMMARY_FIELDS.values():
        assert unit and meaning
    # A's 0.15 m position error is explained where the field is
    assert "past the reachable boundary" in SUMMARY_FIELDS["max_position_error"][1]


def test_paper_comparison_rows(written):
    s = json.loads((written / "B" / "summary.json").read_text())
    rows = s["paper_comparison"]["rows"]
    assert [r["reading"] for r in rows] == [
        "paper", "chosen", "no-reconstruction", "type3-pose", "type3-pose-own-phi",
        "type3-pose-no-reconstruction"]
    assert rows[0]["t3_s"] == 1.7 and rows[0]["t2_s"] == 3.5
    chosen = rows[1]
    assert chosen["t2_s"] == s["bound_reached_time"][1]
    assert chosen["max_y_deviation"] == s["max_position_error_xyz"][1]
    assert chosen["max_rotation_error"] == s["max_rotation_error"]
    by_name = {v["name"]: v for v in s["variants"]}
    for r in rows[2:]:
        v = by_name[r["reading"]]
        assert r["t3_s"] == v["bound_reached_time"][2]
        assert r["min_m3_ratio"] == v["min_manipulability_ratio"][2]
        # through the Type 3 pose the arm starts elsewhere than through the Type 2 pose
        assert (v["start_q_deg"] != s["start_q_deg"]) == r["reading"].startswith("type3")


@pytest.mark.parametrize("name", ["A", "B"])
def test_summary_contract(written, name):
    s = json.loads((written / name / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s)
    steps = {"A": 200, "B": 150}[name]
    assert s["steps"] == steps
    assert isinstance(s["wall_time_s"], float) and s["wall_time_s"] > 0
    for key in ("bound_reached_time", "min_manipulability_ratio"):
        assert len(s[key]) == 4
        assert all(v is None or isinstance(v, float) for v in s[key])
    bounds = s["manipulability_bounds"]
    for b, r in zip(bounds, s["min_manipulability_ratio"], strict=True):
        assert (r is None) == (b == 0.0)
    for key in ("max_joint_speed", "max_position_error", "max_rotation_error",
                "max_sew_error", "max_sew_deviation"):
        assert isinstance(s[key], float) and np.isfinite(s[key]) and s[key] >= 0.0
    if name == "B":
        names = {v["name"] for v in s["variants"]}
        assert {"task-m", "xi-held", "no-reconstruction"} <= names


@pytest.mark.parametrize("name", ["A", "B"])
def test_csv_columns_and_rows(written, name):
    path = written / name / "log.csv"
    with path.open() as f:
        header = next(csv.reader(f))
    assert header == [c[0] for c in CSV_COLUMNS]
    assert set(REQUIRED_COLUMNS) <= set(header)
    data = np.genfromtxt(path, delimiter=",", skip_header=1)
    s = json.loads((written / name / "summary.json").read_text())
    assert data.shape == (s["steps"], len(header))
    col = {n: data[:, i] for i, n in enumerate(header)}
    np.testing.assert_allclose(np.diff(col["t"]), 0.01, atol=1e-9)
    assert np.all(np.isfinite(data[:, : header.index("phi")]))
    assert np.max(np.abs(np.column_stack([col[f"qd{i}"] for i in range(1, 9)]))) == \
        pytest.approx(s["max_joint_speed"])
    assert set(np.unique(col["recon2"])) <= {0.0, 1.0}
    for a in "xyz":
        np.testing.assert_allclose(col[f"e{a}"], col[f"p{a}_cmd"] - col[f"p{a}"], atol=1e-9)
    np.testing.assert_allclose(col["xi_err"], col["xi_cmd"] - col["xi"], atol=1e-9)
    wrapped = (col["phi_cmd"] - col["phi"] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(col["phi_err"], wrapped, atol=1e-9)
    assert np.max(np.abs(col["ey"])) == pytest.approx(s["max_position_error_xyz"][1], rel=1e-6)
    text = (written / name / "columns.txt").read_text()
    for n, unit, _ in CSV_COLUMNS:
        assert f"{n} " in text and f"[{unit}]" in text


@pytest.mark.parametrize("name", ["A", "B"])
def test_bag_opens_with_three_topics(written, name):
    from rosbags.rosbag2 import Reader

    steps = json.loads((written / name / "summary.json").read_text())["steps"]
    store = outputs._typestore(find_msg_dir())
    with Reader(written / name / "bag") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        assert counts == {t: steps for t in outputs.BAG_TOPICS}
        assert types == outputs.BAG_TOPICS
        assert all(c.msgdef.data for c in reader.connections)  # definitions embedded
        assert reader.message_count == 3 * steps
        seen = {}
        for conn, ts, raw in reader.messages():
            if conn.topic not in seen:
                seen[conn.topic] = (ts, store.deserialize_cdr(raw, conn.msgtype))
    ts, js = seen["/joint_states"]
    assert list(js.name) == list(JOINT_NAMES)
    assert js.position.shape == (8,) and js.velocity.shape == (8,)
    assert js.header.stamp.sec * 10**9 + js.header.stamp.nanosec == ts
    _, cmd = seen["/mgaxos/task_command"]
    assert cmd.header.frame_id == "mgaxos_base"
    assert cmd.handle_position_active and cmd.handle_rotation_active
    q = np.array([cmd.handle_orientation.x, cmd.handle_orientation.y,
                  cmd.handle_orientation.z, cmd.handle_orientation.w])
    assert np.linalg.norm(q) == pytest.approx(1.0)
    _, st = seen["/mgaxos/tpik_status"]
    assert list(st.task_names) == ["scapula", "handle_position", "handle_rotation", "sew"]
    assert len(st.manipulability) == len(st.reconstructing) == len(st.task_error) == 4
    assert st.state == 3  # STATE_TRACKING
    meta = yaml.safe_load((written / name / "bag" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == 3 * steps


def test_cli_options_and_env(tmp_path, monkeypatch, capsys):
    config = _short_config(tmp_path, {"A": 0.5}, keep_variants=False)
    monkeypatch.setenv("MGAXOS_CONFIG_DIR", str(config))
    out = tmp_path / "out"
    assert main(["--scenario", "A", "--out", str(out), "--no-bag", "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert str(out / "A" / "log.csv") in printed and "results are in" in printed
    assert (out / "A" / "summary.json").is_file()
    assert not (out / "A" / "bag").exists() and not (out / "A" / "stick_figure.png").exists()
    assert main(["--scenario", "A", "--out", str(out), "--no-bag", "--no-plots",
                 "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_cli_bad_scenario_exits_non_zero(tmp_path, capsys):
    config = _short_config(tmp_path, {"A": 0.5}, keep_variants=False)
    assert main(["--scenario", "Q", "--config-dir", str(config), "--out", str(tmp_path)]) == 2
    assert "scenario_Q.yaml" in capsys.readouterr().err
    bad = yaml.safe_load((config / "scenario_A.yaml").read_text())
    bad["solver"]["transition_bounds"] = [0.02, 0.02]
    (config / "scenario_A.yaml").write_text(yaml.safe_dump(bad))
    assert main(["--scenario", "A", "--config-dir", str(config), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "solver.transition_bounds" in err and "Traceback" not in err
    assert main(["--config-dir", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2


def test_config_dir_from_the_source_checkout(monkeypatch):
    monkeypatch.delenv("MGAXOS_CONFIG_DIR", raising=False)
    assert find_config_dir().resolve() == CONFIG.resolve()


def test_run_and_write_without_variants(tmp_path):
    from mgaxos_trajectory.scenario import load_scenario

    config = _short_config(tmp_path, {"B": 0.3})
    s = run_and_write(load_scenario("B", config), tmp_path / "o", plots=False, bag=False,
                      variants=False, quiet=True)
    assert "variants" not in s and s["steps"] == 30


def test_cli_scenario_given_as_a_path(tmp_path, capsys):
    config = _short_config(tmp_path, {"A": 0.3}, keep_variants=False)
    missing = tmp_path / "x.yaml"
    assert main(["--scenario", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"--scenario {missing}: no such file" in err and "scenario_/" not in err
    out = tmp_path / "o"
    assert main(["--scenario", str(config / "scenario_A.yaml"), "--out", str(out), "--no-bag",
                 "--no-plots", "--quiet"]) == 0
    assert (out / "A" / "summary.json").is_file() and (out / "index.html").is_file()


@pytest.mark.parametrize("case", ["out-is-a-file", "out-under-a-file", "folder-is-a-file"])
def test_cli_unusable_out_is_one_line_and_no_results_line(tmp_path, capsys, case):
    config = _short_config(tmp_path, {"A": 0.3}, keep_variants=False)
    a_file = tmp_path / "README.md"
    a_file.write_text("not a directory\n")
    out = {"out-is-a-file": a_file, "out-under-a-file": a_file / "sub",
           "folder-is-a-file": tmp_path / "res"}[case]
    if case == "folder-is-a-file":
        out.mkdir()
        (out / "A").write_text("a file where the results of A go\n")
    code = main(["--scenario", "A", "--config-dir", str(config), "--out", str(out),
                 "--no-bag", "--no-plots"])
    cap = capsys.readouterr()
    assert code == 2
    assert cap.err.startswith("mgaxos-sim: error: ") and cap.err.count("\n") == 1
    assert str(out if case != "folder-is-a-file" else out / "A") in cap.err
    assert "results are in" not in cap.out and "== scenario" not in cap.out  # nothing ran
    assert a_file.read_text() == "not a directory\n"


def test_cli_failed_write_never_says_where_the_results_are(tmp_path, capsys, monkeypatch):
    from mgaxos_trajectory.sim import simulate

    config = _short_config(tmp_path, {"A": 0.3}, keep_variants=False)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(simulate, "write_csv", disk_full)
    code = main(["--scenario", "A", "--config-dir", str(config), "--out", str(tmp_path / "o"),
                 "--no-bag", "--no-plots"])
    cap = capsys.readouterr()
    assert code == 1
    assert "No space left on device" in cap.err and "incomplete" in cap.err
    assert "results are in" not in cap.out and "Traceback" not in cap.err


def test_cli_bad_field_names_the_field_and_the_value(tmp_path, capsys):
    config = _short_config(tmp_path, {"A": 0.3}, keep_variants=False)
    raw = yaml.safe_load((config / "scenario_A.yaml").read_text())
    raw["solver"]["dt"] = "fast"
    (config / "scenario_A.yaml").write_text(yaml.safe_dump(raw))
    assert main(["--scenario", "A", "--config-dir", str(config), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "solver.dt: expected a number, got 'fast'" in err and err.count("\n") == 1


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only directories")
def test_cli_read_only_out_is_one_line(tmp_path, capsys):
    config = _short_config(tmp_path, {"A": 0.3}, keep_variants=False)
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        code = main(["--scenario", "A", "--config-dir", str(config), "--out", str(out),
                     "--no-bag", "--no-plots"])
    finally:
        out.chmod(0o700)
    cap = capsys.readouterr()
    assert code == 2
    assert cap.err == f"mgaxos-sim: error: --out {out}: the directory is not writable\n"
    assert "results are in" not in cap.out
