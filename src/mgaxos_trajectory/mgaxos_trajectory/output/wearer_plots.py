"""Figures of a wearer scenario: this project's wearer mode beside the baseline, same wearer.

Drawn like :mod:`.plots` (matplotlib Agg, 880 px wide, plain tick labels, legends outside the
data area, the largest values in the legends). Each ``figure_*`` takes the logs of one
scenario by controller name (``{"wearer": log, "baseline": log}``; the baseline may be
missing) and returns a Figure; :func:`plot_wearer` writes :data:`WEARER_FIGURES` (the wall
figure only for a scene with a wall). Units on the axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mgaxos_kinematics.dh import SENSOR_NAMES
from mgaxos_kinematics.tasks import TASK_NAMES

from ..sim.wearer_runner import ENERGY_TOLERANCE, WearerRunLog
from .plots import _fixed_layout, _legend_right, _new, _save, _style, _title

__all__ = [
    "WEARER_FIGURES",
    "figure_cuff_forces",
    "figure_hand_path",
    "figure_manipulability_ratio",
    "figure_port_energy",
    "figure_wall",
    "plot_wearer",
]

#: File name -> what it shows, the figures of a wearer scenario in the order of the report.
WEARER_FIGURES: dict[str, str] = {
    "cuff_forces.png": "interaction force |f| at each cuff vs time, this project's wearer "
                       "mode and the baseline with the same wearer (RMS and peak in the "
                       "legends; dotted: the coupling's saturation)",
    "hand_path.png": "the person's hand and the arm's handle point x, y, z vs time (and "
                     "where the intention puts the hand), and the distance between them",
    "port_energy.png": "energy the wearer has put in at each sensor port since the start (< 0: "
                       "the arm gave energy back; dashed: the -0.15 J tolerance) and the "
                       "passivity controller's damping factor",
    "manipulability_ratio.png": "m_i / m_bar_i of every bounded task whose index moves (not "
                                "the scapula's m1, always 1) for both controllers (1: at the "
                                "bound; dotted: 0.98)",
    "wall.png": "scenes with a wall: the handle's distance to it (< 0: inside) and the "
                "wearer's push into it",
}

_LABEL = {"wearer": "this project", "baseline": "baseline"}
_STYLE = {"wearer": {"color": "C0", "lw": 1.8}, "baseline": {"color": "C1", "lw": 1.4,
                                                             "ls": "--"}}


def _runs(logs: dict[str, WearerRunLog]):
    return [(name, logs[name]) for name in ("wearer", "baseline") if name in logs]


def _main(logs: dict[str, WearerRunLog]) -> WearerRunLog:
    return logs["wearer"] if "wearer" in logs else next(iter(logs.values()))


def figure_cuff_forces(logs: dict[str, WearerRunLog]):
    """|f| [N] of the three cuffs vs time, one panel each, both controllers."""
    fig, axes = _new(3, 1, 7.2, sharex=True)
    axes = axes[:, 0]
    main = _main(logs)
    for i, ax in enumerate(axes):
        for name, log in _runs(logs):
            f = log.force[:, i]
            rms = float(np.sqrt(np.mean(f * f)))
            ax.plot(log.t, f, label=f"{_LABEL[name]}: RMS {rms:.3g} N, peak {f.max():.3g} N",
                    **_STYLE[name])
        ax.axhline(main.max_force[i], color="gray", ls=":", lw=1.0,
                   label=f"saturation {main.max_force[i]:g} N")
        ax.set_ylim(bottom=0.0)
        _style(ax, f"{SENSOR_NAMES[i]} |f| [N]")
        _legend_right(ax)
    axes[-1].set_xlabel("time [s]")
    _title(fig, f"{main.scenario.name}: interaction force at each cuff")
    _fixed_layout(fig)
    return fig


def figure_hand_path(logs: dict[str, WearerRunLog]):
    """The hand and the handle point x, y, z [m] vs time, and |handle - hand| [mm]."""
    fig, axes = _new(4, 1, 8.4, sharex=True)
    axes = axes[:, 0]
    main = _main(logs)
    for j, a in enumerate("xyz"):
        ax = axes[j]
        ax.plot(main.t, main.intended[:, j], color="gray", ls=":", lw=1.2,
                label="intended hand")
        ax.plot(main.t, main.hand[:, j], color="k", lw=2.4, alpha=0.35, label="person's hand")
        for name, log in _runs(logs):
            ax.plot(log.t, log.handle[:, j], label=f"{_LABEL[name]}: handle", **_STYLE[name])
        _style(ax, f"{a}0 [m]")
        _legend_right(ax)
    for name, log in _runs(logs):
        err = 1e3 * np.linalg.norm(log.handle - log.hand, axis=1)
        axes[3].plot(log.t, err, label=f"{_LABEL[name]}: max {err.max():.3g} mm",
                     **_STYLE[name])
    axes[3].set_ylim(bottom=0.0)
    _style(axes[3], "|handle - hand| [mm]", "time [s]")
    _legend_right(axes[3])
    _title(fig, f"{main.scenario.name}: the person's hand and the arm's handle (base frame)")
    _fixed_layout(fig)
    return fig


def figure_port_energy(logs: dict[str, WearerRunLog]):
    """Port energies [J] (one panel per sensor) and the damping factor (this project's)."""
    fig, axes = _new(4, 1, 8.4, sharex=True)
    axes = axes[:, 0]
    main = _main(logs)
    for i in range(3):
        ax = axes[i]
        for name, log in _runs(logs):
            e = log.port_energy[:, i]
            ax.plot(log.t, e, label=f"{_LABEL[name]}: min {e.min():.3g} J", **_STYLE[name])
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axhline(ENERGY_TOLERANCE, color="r", ls="--", lw=1.0,
                   label=f"tolerance {ENERGY_TOLERANCE:g} J")
        _style(ax, f"{SENSOR_NAMES[i]} [J]")
        _legend_right(ax)
    if "wearer" in logs:
        d = logs["wearer"].damping
        axes[3].plot(main.t, d, color="C0", lw=1.8, label=f"max {d.max():.3g}")
        _legend_right(axes[3])
    axes[3].set_ylim(bottom=0.0)
    _style(axes[3], "damping factor [-]", "time [s]")
    _title(fig, f"{main.scenario.name}: energy at each sensor port (integral of w . v)")
    _fixed_layout(fig)
    return fig


def figure_manipulability_ratio(logs: dict[str, WearerRunLog]):
    """m_i / m_bar_i of every task with a bound, both controllers."""
    main = _main(logs)
    # tasks with a bound whose index moves (the scapula's m1 is 1 at every pose)
    tasks = [i for i, b in enumerate(main.bounds) if b > 0.0
             and any(np.nanmax(lg.m[:, i]) - np.nanmin(lg.m[:, i]) > 1e-9
                     for _, lg in _runs(logs) if np.isfinite(lg.m[:, i]).any())]
    fig, axes = _new(max(len(tasks), 1), 1, 1.9 * max(len(tasks), 1) + 0.9, sharex=True)
    axes = axes[:, 0]
    for ax, i in zip(axes, tasks, strict=False):
        top = 1.0
        for name, log in _runs(logs):
            r = log.m[:, i] / log.bounds[i]
            fin = r[np.isfinite(r)]
            if fin.size:
                top = max(top, float(fin.max()))
            ax.plot(log.t, r, label=f"{_LABEL[name]}: min "
                    f"{(fin.min() if fin.size else float('nan')):.3g}", **_STYLE[name])
        ax.axhline(1.0, color="r", ls="--", lw=1.0, label="at the bound")
        ax.axhline(0.98, color="r", ls=":", lw=1.0, label="0.98")
        ax.set_ylim(0.0, 1.08 * top)
        _style(ax, f"m{i + 1}/m{i + 1}_bar ({TASK_NAMES[i]})")
        _legend_right(ax)
    axes[-1].set_xlabel("time [s]")
    _title(fig, f"{main.scenario.name}: manipulability over its bound, per task")
    _fixed_layout(fig)
    return fig


def figure_wall(logs: dict[str, WearerRunLog]):
    """Distance to the nearest wall [mm] and the wearer's push into it [N]."""
    main = _main(logs)
    wall = main.scenario.fixtures.walls[0]
    fig, axes = _new(2, 1, 5.0, sharex=True)
    axes = axes[:, 0]
    for name, log in _runs(logs):
        d = 1e3 * log.wall_distance
        axes[0].plot(log.t, d, label=f"{_LABEL[name]}: min {d.min():.3g} mm", **_STYLE[name])
        push = -(log.force_base.sum(axis=1) @ wall.normal)
        axes[1].plot(log.t, push, label=f"{_LABEL[name]}: max {push.max():.3g} N",
                     **_STYLE[name])
    axes[0].axhline(0.0, color="r", lw=1.0, label="the wall")
    axes[1].axhline(0.0, color="k", lw=0.6)
    _style(axes[0], "distance [mm]")
    _style(axes[1], "push into it [N]", "time [s]")
    for ax in axes:
        _legend_right(ax)
    _title(fig, f"{main.scenario.name}: the handle at the wall '{wall.name}' (all three "
                "cuffs' forces along its normal)")
    _fixed_layout(fig)
    return fig


_BUILDERS = {
    "cuff_forces.png": figure_cuff_forces,
    "hand_path.png": figure_hand_path,
    "port_energy.png": figure_port_energy,
    "manipulability_ratio.png": figure_manipulability_ratio,
    "wall.png": figure_wall,
}
assert list(_BUILDERS) == list(WEARER_FIGURES)


def plot_wearer(logs: dict[str, WearerRunLog], folder: Path) -> list[Path]:
    """The figures of :data:`WEARER_FIGURES` into ``folder`` (wall.png only with a wall)."""
    folder = Path(folder)
    walls = bool(_main(logs).scenario.fixtures.walls)
    return [_save(build(logs), folder / name) for name, build in _BUILDERS.items()
            if name != "wall.png" or walls]
