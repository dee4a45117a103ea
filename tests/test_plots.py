"""The figures, read back: panels, tick labels, markers, legends, scales and fonts.

Built (once per module) from scenario B in full (7 s simulated, its m2 reaches its bound) and
a 3 s cut of A (enough for its constant rotation of ~90 deg, which once gave offset tick
labels, and for the joint-6 stop 10 deg from its trajectory). The PNG files themselves are
read in test_outputs.py.
"""

from __future__ import annotations

import copy
import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from mgaxos_trajectory.output import plots
from mgaxos_trajectory.scenario import load_scenario, parse_scenario
from mgaxos_trajectory.sim.runner import run_scenario, summarize

CONFIG = Path(__file__).resolve().parents[1] / "config"
BUILDERS = {
    "handle_position.png": (plots.figure_handle_position, 1),
    "task_errors.png": (plots.figure_task_errors, 4),
    "manipulability.png": (plots.figure_manipulability, 4),
    "rotation_sew.png": (plots.figure_rotation_sew, 4),
    "joint_angles.png": (plots.figure_joint_angles, 8),
    "stick_figure.png": (plots.figure_stick, 2),
}


@pytest.fixture(scope="module")
def run_b():
    sc = load_scenario("B", CONFIG)
    log = run_scenario(sc)
    return sc, log, summarize(log)


@pytest.fixture(scope="module")
def run_a_short():
    raw = copy.deepcopy(yaml.safe_load((CONFIG / "scenario_A.yaml").read_text()))
    raw["duration"] = 3.0
    log = run_scenario(parse_scenario(raw, "A-short"))
    return log, summarize(log)


#: The figures read back: every figure of B, and those of A whose content differs in kind
#: (its ~90 deg rotation, its joint-6 stop, its arm pointing forward, its bound on m1).
CASES = [("B", name) for name in BUILDERS] + [
    ("A", name) for name in ("manipulability.png", "rotation_sew.png", "joint_angles.png",
                             "stick_figure.png")
]


@pytest.fixture(scope="module")
def figures(run_a_short, run_b):
    """The figures of CASES, each built and drawn once: {(A|B, file name): Figure}."""
    runs = {"A": run_a_short, "B": run_b[1:]}
    out = {(which, name): _drawn(BUILDERS[name][0](*runs[which])) for which, name in CASES}
    yield out
    for fig in out.values():
        _close(fig)


def _data_axes(fig):
    return [ax for ax in fig.axes if ax.axison]


def _drawn(fig):
    fig.canvas.draw()
    return fig


def _close(fig):
    plots._plt().close(fig)


def test_the_builders_are_the_scenario_figures():
    assert set(BUILDERS) == set(plots.SCENARIO_FIGURES)


@pytest.mark.parametrize("which, name", CASES)
def test_panels_tick_labels_and_fonts(which, name, figures):
    fig = figures[which, name]
    panels = BUILDERS[name][1]
    axes = _data_axes(fig)
    assert len(axes) == panels
    renderer = fig.canvas.get_renderer()
    for ax in axes:
        # no offset (1e-5+8.99999e1) and no multiplier (1e-5) on any axis
        assert ax.yaxis.get_offset_text().get_text() == "", (name, ax.get_ylabel())
        assert ax.xaxis.get_offset_text().get_text() == "", (name, ax.get_xlabel())
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        assert labels and all("e" not in lab.lower() for lab in labels), labels
        assert ax.get_ylabel()
    # legible at 100 %: 880 px wide, no text under 8 pt
    assert fig.get_size_inches()[0] * plots.DPI == pytest.approx(880)
    for text in fig.findobj(lambda a: hasattr(a, "get_fontsize") and hasattr(a, "get_text")):
        if text.get_text() and text.get_visible():
            assert text.get_fontsize() >= 8, (name, text.get_text())
    # nothing drawn outside the figure
    fig_box = fig.bbox
    for ax in axes:
        box = ax.get_tightbbox(renderer)
        assert box.x0 >= fig_box.x0 - 2 and box.x1 <= fig_box.x1 + 2, name


def test_manipulability_marker_sits_in_the_m2_panel(run_b, figures):
    summary = run_b[2]
    t2 = summary["bound_reached_time"][1]
    assert t2 is not None
    fig = figures["B", "manipulability.png"]
    axes = _data_axes(fig)
    for i, ax in enumerate(axes):
        marks = [ln for ln in ax.get_lines() if "at its bound" in str(ln.get_label())]
        if i == 1:
            assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(t2)
            assert "m2" in marks[0].get_label()
        else:
            assert marks == [], i


def test_manipulability_legends_outside_the_data_and_units(figures):
    fig = figures["B", "manipulability.png"]
    r = fig.canvas.get_renderer()
    axes = _data_axes(fig)
    assert [ax.get_ylabel() for ax in axes] == ["m1 [-]", "m2 [m^3]", "m3 [-]", "m4 [-]"]
    for ax in axes:
        leg = ax.get_legend()
        assert leg is not None
        assert leg.get_window_extent(r).x0 >= ax.get_window_extent(r).x1
    # the bands are drawn: transition region of m2 from 0.02 to 0.04
    labels = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert any("transition region" in lab for lab in labels)
    assert any("reconstructing" in lab for lab in labels)


def test_rotation_sew_plots_deviations_with_a_minimum_span(run_b, run_a_short, figures):
    for which, (log, _) in (("B", run_b[1:]), ("A", run_a_short)):
        fig = figures[which, "rotation_sew.png"]
        rot, sew, xi, el = _data_axes(fig)
        lines = {ln.get_label().split("\n")[0]: ln for ln in rot.get_lines()}
        dev = next(ln for k, ln in lines.items() if k.startswith("|log R_h|"))
        y = np.asarray(dev.get_ydata())
        assert y[0] == 0.0  # a deviation from the start value
        assert np.max(np.abs(y)) < 0.01  # (the run holds the rotation)
        lo, hi = rot.get_ylim()
        assert hi - lo >= 2 * plots.MIN_SPAN_DEG and lo < 0 < hi
        # the rotation error is a curve of the same axes and in the legend
        legend = [t.get_text() for t in rot.get_legend().get_texts()]
        assert any(t.startswith("rotation error") for t in legend)
        err = next(ln for k, ln in lines.items() if k.startswith("rotation error"))
        np.testing.assert_allclose(err.get_ydata(), np.degrees(log.rotation_error()))
        lo, hi = sew.get_ylim()
        assert hi - lo >= 2 * plots.MIN_SPAN_DEG
        # xi drawn over a wider band of its command; the elevation unscaled, in degrees
        widths = {ln.get_label().split("\n")[0]: ln.get_linewidth() for ln in xi.get_lines()}
        assert widths["xi command (wide band)"] > 3 * widths["xi"]
        np.testing.assert_allclose(el.get_lines()[0].get_ydata(), np.degrees(log.elevation))
        assert "/ 10" not in " ".join(str(ln.get_label()) for ln in el.get_lines())


def test_task_errors_show_each_component(run_b, figures):
    log = run_b[1]
    fig = figures["B", "task_errors.png"]
    pos, rot, sew, xi = _data_axes(fig)
    comps = [ln for ln in pos.get_lines() if str(ln.get_label()).startswith("e")]
    assert [ln.get_label()[:2] for ln in comps] == ["ex", "ey", "ez"]
    for j, ln in enumerate(comps):
        np.testing.assert_allclose(ln.get_ydata(), 1e3 * (log.p_cmd[:, j] - log.p[:, j]))
    assert pos.get_ylabel() == "position error [mm]"
    np.testing.assert_allclose(rot.get_lines()[0].get_ydata(),
                               np.degrees(log.rotation_error()))
    np.testing.assert_allclose(sew.get_lines()[0].get_ydata(), np.degrees(log.sew_error()))
    np.testing.assert_allclose(xi.get_lines()[0].get_ydata(),
                               np.degrees(log.xi_cmd - log.q[:, 0]))
    # B's y error (the paper's y motion) is visible: tens of millimetres
    assert 20.0 < np.max(np.abs(comps[1].get_ydata())) < 100.0


def test_joint_angles_with_their_limits(run_a_short, figures):
    log = run_a_short[0]
    fig = figures["A", "joint_angles.png"]
    panels = _data_axes(fig)
    assert len(panels) == 8
    # in the joints' order (the grid is filled column by column)
    axes = sorted(panels, key=lambda ax: int(ax.get_title().split()[0][len("theta"):]))
    lim = log.model.limits
    for j, ax in enumerate(axes):
        title = ax.get_title()
        assert f"theta{j + 1}" in title
        assert f"{np.degrees(lim.lower[j]):g} to {np.degrees(lim.upper[j]):g} deg" in title
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), np.degrees(log.q[:, j]))
        lo, hi = ax.get_ylim()
        for ln in ax.get_lines()[1:]:
            if ln.get_label() == "hard stop":
                assert lo <= ln.get_ydata()[0] <= hi
    # theta6 = 0 in A, 10 deg above its -10 deg stop: the stop is drawn in its panel
    stops6 = [ln.get_ydata()[0] for ln in axes[5].get_lines() if ln.get_label() == "hard stop"]
    assert stops6 == [pytest.approx(-10.0)]


def _pixels_per_metre(ax):
    (x0, y0), (x1, y1) = ax.transData.transform([(0.0, 0.0), (1.0, 1.0)])
    return x1 - x0, y1 - y0


@pytest.mark.parametrize("which", ["A", "B"])
def test_stick_figure_one_scale_readable_labels(which, figures):
    fig = figures[which, "stick_figure.png"]
    front, side = _data_axes(fig)
    assert front.get_ylim() == side.get_ylim()
    sx_f, sz_f = _pixels_per_metre(front)
    sx_s, sz_s = _pixels_per_metre(side)
    assert sx_f == pytest.approx(sz_f, rel=0.02)  # equal aspect
    assert sx_s == pytest.approx(sz_s, rel=0.02)
    assert sx_f == pytest.approx(sx_s, rel=0.02)  # one scale for both views
    assert np.diff(front.get_xlim())[0] >= plots.STICK_MIN_SPAN - 1e-9  # no sliver
    assert "from the front" not in front.get_title()
    r = fig.canvas.get_renderer()
    for ax in (front, side):
        boxes = [t.get_window_extent(r) for t in ax.texts]
        assert {"B", "S", "E", "W", "H"} <= {
            s.strip() for t in ax.texts for s in t.get_text().split(",")
        }
        for b1, b2 in itertools.combinations(boxes, 2):
            assert not b1.overlaps(b2), [t.get_text() for t in ax.texts]
        paths = [ln for ln in ax.get_lines() if "path" in str(ln.get_label())]
        assert len(paths) == 2
        for ln in paths:
            assert ln.get_linewidth() >= 1.5 and (ln.get_alpha() or 1.0) >= 0.9


def test_paper_comparison_figure(run_b):
    sc, log, _ = run_b
    # the compared runs cut to 2 s: the figure's structure does not depend on their length
    compared = [(n, run_scenario(sc.variant(n), steps=200)) for n in sc.paper["compare"]]
    fig = _drawn(plots.figure_paper_comparison(log, compared, sc.paper))
    try:
        m2, m3, rot, ydev = _data_axes(fig)

        def paper_lines(ax):
            return [ln.get_xdata()[0] for ln in ax.get_lines()
                    if str(ln.get_label()).startswith("paper")]

        assert paper_lines(m2) == [3.5] and paper_lines(ydev) == [3.5]
        assert paper_lines(m3) == [1.7] and paper_lines(rot) == [1.7]
        names = [ln.get_label() for ln in rot.get_lines() if not
                 str(ln.get_label()).startswith(("paper", "_"))]
        assert names == ["B (chosen reading)", *sc.paper["compare"]]
        for ax in (m2, m3, rot, ydev):
            assert ax.yaxis.get_offset_text().get_text() == ""
    finally:
        _close(fig)
