"""Figures of a run: one PNG per figure, drawn with matplotlib's Agg backend (no display).

Every ``figure_*`` function builds and returns a matplotlib Figure (the tests read its axes);
the matching ``plot_*`` function saves it as a PNG and closes it. The figures are sized for a
README column at 100 % (:data:`WIDTH_IN` x :data:`DPI` = 880 px wide, 9-11 pt text), tick
labels never carry an offset or a multiplier (``1e-5+8.99999e1``), and quantities that should
stay constant are plotted as deviations with a minimum axis span (:data:`MIN_SPAN_MM`,
:data:`MIN_SPAN_DEG`), so that numerical noise is drawn as the flat line it is; each legend
gives the largest value. Legends sit outside the data area.

Per scenario (:data:`SCENARIO_FIGURES`, paper figure in brackets): handle position [9, 11],
task errors, manipulability [10, 13], rotation/SEW/scapula [12], joint angles, stick figure.
Scenarios with variants add ``variants.png`` and, with a ``paper`` section,
``paper_comparison.png``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mgaxos_kinematics.dh import JOINT_NAMES
from mgaxos_kinematics.tasks import TASK_NAMES

from ..sim.runner import MANIPULABILITY_UNITS, RunLog, first_contact_index

__all__ = [
    "DPI",
    "MIN_SPAN_DEG",
    "MIN_SPAN_MM",
    "SCENARIO_FIGURES",
    "WIDTH_IN",
    "figure_handle_position",
    "figure_joint_angles",
    "figure_manipulability",
    "figure_paper_comparison",
    "figure_rotation_sew",
    "figure_stick",
    "figure_task_errors",
    "figure_variants",
    "plot_all",
    "plot_paper_comparison",
    "plot_variants",
]

#: Resolution and width of every figure: 880 px, a GitHub README column at 100 %.
DPI = 100
WIDTH_IN = 8.8
#: Smallest half-span of an error / deviation axis: 1 mm, 0.1 deg (smaller wiggles stay flat).
MIN_SPAN_MM = 1.0
MIN_SPAN_DEG = 0.1
#: Smallest span of a joint-angle axis [deg].
MIN_JOINT_SPAN_DEG = 20.0
#: A joint limit closer than this to the joint's trajectory is drawn in its panel [deg].
LIMIT_SHOWN_WITHIN_DEG = 30.0

#: File name -> what it shows, the figures of every scenario in the order of the report.
SCENARIO_FIGURES: dict[str, str] = {
    "handle_position.png": "handle position, actual and commanded (paper Figs. 9 and 11)",
    "task_errors.png": "task errors vs time: position error components, rotation error angle, "
                       "SEW angle (phi) and scapula (xi) errors",
    "manipulability.png": "manipulability indices m1-m4 with their bounds and transition "
                          "regions (paper Figs. 10 and 13)",
    "rotation_sew.png": "handle rotation magnitude, SEW angle and scapula angle as deviations "
                        "from their start or command, upper-arm elevation (paper Fig. 12)",
    "joint_angles.png": "the eight joint angles vs time with their hard stops and safety margin",
    "stick_figure.png": "the arm at the start, at the first bound contact and at the end, "
                        "front and side views at one scale",
}
#: Extra figures of a scenario with variants (other readings of the paper).
VARIANT_FIGURES: dict[str, str] = {
    "variants.png": "m2-m4 and the handle's deviation from the commanded path under every "
                    "reading of the paper",
    "paper_comparison.png": "the readings compared with what the paper reports: m2/m2_bar, "
                            "m3/m3_bar, rotation error, y deviation, with the paper's times",
}

_FONT = {"title": 11, "label": 10, "tick": 9, "legend": 9, "note": 9}
_RC = {
    "font.size": _FONT["label"],
    "axes.titlesize": _FONT["title"],
    "axes.labelsize": _FONT["label"],
    "legend.fontsize": _FONT["legend"],
    "xtick.labelsize": _FONT["tick"],
    "ytick.labelsize": _FONT["tick"],
    "axes.formatter.useoffset": False,
    "figure.dpi": DPI,
}
_DEG = np.degrees


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _new(nrows: int, ncols: int, height: float, **kw):
    """A figure WIDTH_IN wide and its axes array (always 2-D); :func:`_fixed_layout` places
    the axes once the legends exist (cheaper than a layout engine, which redoes it at every
    draw)."""
    plt = _plt()
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(nrows, ncols, figsize=(WIDTH_IN, height), squeeze=False,
                                 **kw)
    return fig, axes


def _fixed_layout(fig, *, top_in: float = 0.5, bottom_in: float = 0.55, left_in: float = 0.9,
                  right_in: float | None = None, hspace: float = 0.14,
                  wspace: float = 0.3) -> None:
    """Margins in inches; the right one (default) is as wide as the widest legend placed
    outside the axes, plus a pad."""
    w, h = fig.get_size_inches()
    if right_in is None:
        renderer = fig.canvas.get_renderer()
        widths = [leg.get_window_extent(renderer).width / fig.dpi
                  for ax in fig.axes if (leg := ax.get_legend()) is not None]
        right_in = max(widths, default=0.0) + 0.25
    fig.subplots_adjust(left=left_in / w, right=1.0 - right_in / w, bottom=bottom_in / h,
                        top=1.0 - top_in / h, hspace=hspace, wspace=wspace)


def _style(ax, ylabel: str | None = None, xlabel: str | None = None) -> None:
    """Grid, font sizes and plain tick labels (no offset, no multiplier) on ``ax``."""
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=_FONT["tick"])
    ax.ticklabel_format(axis="both", style="plain", useOffset=False)
    if ylabel is not None:
        ax.set_ylabel(ylabel, fontsize=_FONT["label"])
    if xlabel is not None:
        ax.set_xlabel(xlabel, fontsize=_FONT["label"])


def _legend_right(ax, **kw):
    """Legend outside the data area, to the right of ``ax``."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=_FONT["legend"], **kw)


def _title(fig, text: str) -> None:
    fig.suptitle(text, fontsize=_FONT["title"] + 1)


def _finite(*arrays) -> np.ndarray:
    vals = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays])
    return vals[np.isfinite(vals)]


def _deviation_limits(ax, arrays, min_half: float) -> None:
    """y-limits around 0 and the data, at least +-min_half wide (noise stays flat)."""
    vals = _finite(*arrays)
    lo = min(float(vals.min()), 0.0) if vals.size else 0.0
    hi = max(float(vals.max()), 0.0) if vals.size else 0.0
    pad = 0.08 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if hi - lo < 2.0 * min_half:
        c = 0.5 * (hi + lo)
        lo, hi = c - min_half, c + min_half
    ax.set_ylim(lo, hi)


def _span_limits(ax, arrays, min_span: float, extra=()) -> None:
    """y-limits over the data (and ``extra`` values), at least ``min_span`` wide."""
    vals = _finite(*arrays, np.asarray(extra, dtype=float))
    lo, hi = float(vals.min()), float(vals.max())
    pad = 0.08 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if hi - lo < min_span:
        c = 0.5 * (hi + lo)
        lo, hi = c - 0.5 * min_span, c + 0.5 * min_span
    ax.set_ylim(lo, hi)


def _absmax(x) -> float:
    v = _finite(x)
    return float(np.max(np.abs(v))) if v.size else float("nan")


def _bound_times(summary: dict | None) -> list[tuple[int, float]]:
    """(task index, time) of every task that reached its bound."""
    if not summary:
        return []
    return [(i, t) for i, t in enumerate(summary.get("bound_reached_time", [])) if t is not None]


def _mark_bounds(ax, summary: dict | None, only: int | None = None, label: bool = True) -> None:
    """Vertical dotted lines at the bound-reached times (of task ``only``, or of all)."""
    for i, t in _bound_times(summary):
        if only is not None and i != only:
            continue
        ax.axvline(t, color="purple", lw=1.2, ls=":",
                   label=f"m{i + 1} at its bound ({t:.2f} s)" if label else None)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


# --------------------------------------------------------------------------- the figures
def figure_handle_position(log: RunLog, summary: dict | None = None):
    """Handle position x, y, z [m], actual (solid) and commanded (dashed) (Figs. 9, 11)."""
    fig, axes = _new(1, 1, 4.0)
    ax = axes[0, 0]
    for j, a in enumerate("xyz"):
        ax.plot(log.t, log.p[:, j], color=f"C{j}", lw=1.8, label=f"p{a}")
        ax.plot(log.t, log.p_cmd[:, j], color=f"C{j}", ls="--", lw=1.2, label=f"p{a} command")
    _mark_bounds(ax, summary)
    _style(ax, "handle position [m]", "time [s]")
    _legend_right(ax)
    ax.set_title(f"Scenario {log.scenario.name}: handle position (base frame 0)")
    _fixed_layout(fig, top_in=0.35)
    return fig


def figure_task_errors(log: RunLog, summary: dict | None = None):
    """Task errors vs time: position error components [mm], rotation error angle, SEW angle
    error and scapula error [deg]; four panels (a task not commanded is marked so)."""
    fig, axes = _new(4, 1, 8.4, sharex=True)
    axes = axes[:, 0]
    e = 1e3 * (log.p_cmd - log.p)
    ax = axes[0]
    if log.active[1]:
        for j, a in enumerate("xyz"):
            ax.plot(log.t, e[:, j], color=f"C{j}", lw=1.5,
                    label=f"e{a}, max |e{a}| {_absmax(e[:, j]):.3g} mm")
        _deviation_limits(ax, [e], MIN_SPAN_MM)
    rows = [
        (axes[1], log.active[2], _DEG(log.rotation_error()), "C3",
         "|log(R_cmd R^T)|", "rotation error [deg]"),
        (axes[2], log.active[3], _DEG(log.sew_error()), "C4",
         "phi_cmd - phi", "SEW angle error [deg]"),
        (axes[3], log.active[0], _DEG(log.xi_cmd - log.q[:, 0]), "C5",
         "xi_cmd - xi", "scapula error [deg]"),
    ]
    for ax_, active, y, color, name, ylabel in rows:
        if active:
            ax_.plot(log.t, y, color=color, lw=1.5,
                     label=f"{name}\nmax |.| {_absmax(y):.3g} deg")
            _deviation_limits(ax_, [y], MIN_SPAN_DEG)
        _style(ax_, ylabel)
    _style(axes[0], "position error [mm]")
    for ax_, active in zip(axes, (log.active[1], log.active[2], log.active[3], log.active[0]),
                           strict=True):
        if not active:
            ax_.text(0.5, 0.5, "task not commanded", transform=ax_.transAxes, ha="center",
                     va="center", fontsize=_FONT["note"])
        _mark_bounds(ax_, summary, label=ax_ is axes[0])
        if ax_.get_legend_handles_labels()[0]:
            _legend_right(ax_)
    axes[-1].set_xlabel("time [s]", fontsize=_FONT["label"])
    _title(fig, f"Scenario {log.scenario.name}: task errors (command - actual; "
                f"axes at least ±{MIN_SPAN_MM:g} mm / ±{MIN_SPAN_DEG:g} deg)")
    _fixed_layout(fig)
    return fig


def figure_manipulability(log: RunLog, summary: dict | None = None):
    """m_1..m_4, one panel each, with the bound (dashed), the transition region (shaded),
    reconstruction (grey) and, in task i's panel, the time m_i reached its bound."""
    fig, axes = _new(4, 1, 8.8, sharex=True)
    axes = axes[:, 0]
    bounds, widths = log.bounds, log.transition_bounds
    for i, ax in enumerate(axes):
        m = log.m[:, i]
        ax.plot(log.t, m, color=f"C{i}", lw=1.8, label=f"m{i + 1} ({TASK_NAMES[i]})")
        if bounds[i] > 0.0:
            ax.axhline(bounds[i], color="r", ls="--", lw=1.0, label=f"bound {bounds[i]:g}")
            if widths[i] > 0.0:
                ax.axhspan(bounds[i], bounds[i] + widths[i], color="orange", alpha=0.18,
                           label=f"transition region (to {bounds[i] + widths[i]:g})")
        rec = log.recon[:, i]
        if rec.any():
            ax.fill_between(log.t, 0, 1, where=rec, transform=ax.get_xaxis_transform(),
                            color="gray", alpha=0.18, label="reconstructing")
        _mark_bounds(ax, summary, only=i)
        fin = m[np.isfinite(m)]
        hi = float(fin.max()) if fin.size else 1.0
        top = max(hi, bounds[i] + widths[i]) * 1.1
        ax.set_ylim(0.0, top if top > 0 else 1.0)
        _style(ax, f"m{i + 1} [{MANIPULABILITY_UNITS[i]}]")
        _legend_right(ax)
    axes[-1].set_xlabel("time [s]", fontsize=_FONT["label"])
    _title(fig, f"Scenario {log.scenario.name}: manipulability indices "
                f"({log.scenario.solver.manipulability_source} Jacobians; m2 in m^3, "
                "m1, m3, m4 dimensionless)")
    _fixed_layout(fig)
    return fig


def figure_rotation_sew(log: RunLog, summary: dict | None = None):
    """Fig. 12 and its companions, four panels: the handle rotation magnitude |log R_h| as a
    deviation from its start value (actual, commanded) with the rotation error angle; phi as
    a deviation from the start command; xi with its command; the upper-arm elevation."""
    fig, axes = _new(4, 1, 8.8, sharex=True)
    axes = axes[:, 0]
    ax = axes[0]
    mag = _DEG(log.rotation_magnitude())
    mag0 = float(mag[0])
    dev = mag - mag0
    ax.plot(log.t, dev, color="C0", lw=1.8,
            label=f"|log R_h| - {mag0:.2f} deg\n(max |.| {_absmax(dev):.3g} deg)")
    series = [dev]
    if log.active[2]:
        cmd = _DEG(log.rotation_magnitude(True)) - mag0
        err = _DEG(log.rotation_error())
        ax.plot(log.t, cmd, color="C1", ls="--", lw=1.2, label="commanded")
        ax.plot(log.t, err, color="C3", lw=1.2,
                label=f"rotation error\n(max {_absmax(err):.3g} deg)")
        series += [cmd, err]
    _deviation_limits(ax, series, MIN_SPAN_DEG)
    _style(ax, "rotation [deg]")
    ax = axes[1]
    phi0 = float(log.phi_cmd[0]) if log.active[3] else float(log.phi[0])
    dphi = _DEG((log.phi - phi0 + np.pi) % (2 * np.pi) - np.pi)
    ax.plot(log.t, dphi, color="C0", lw=1.8,
            label=f"phi - ({_DEG(phi0):.2f} deg)\n(max |.| {_absmax(dphi):.3g} deg)")
    series = [dphi]
    if log.active[3]:
        dcmd = _DEG((log.phi_cmd - phi0 + np.pi) % (2 * np.pi) - np.pi)
        ax.plot(log.t, dcmd, color="C1", ls="--", lw=1.2, label="phi command")
        series.append(dcmd)
    _deviation_limits(ax, series, MIN_SPAN_DEG)
    _style(ax, "SEW angle [deg]")
    ax = axes[2]
    xi = _DEG(log.q[:, 0])
    if log.active[0]:
        xi_cmd = _DEG(log.xi_cmd)
        ax.plot(log.t, xi_cmd, color="C1", lw=7, alpha=0.35, solid_capstyle="butt",
                label="xi command (wide band)")
        ax.plot(log.t, xi, color="C0", lw=1.5,
                label=f"xi\n(max |xi - xi_cmd| {_absmax(xi - xi_cmd):.3g} deg)")
        _span_limits(ax, [xi, xi_cmd], 2.0)
    else:
        ax.plot(log.t, xi, color="C0", lw=1.5, label="xi (not commanded)")
        _span_limits(ax, [xi], 2.0)
    _style(ax, "scapula xi [deg]")
    ax = axes[3]
    el = _DEG(log.elevation)
    ax.plot(log.t, el, color="C2", lw=1.5, label="upper-arm elevation\n(E - S from -z0)")
    _span_limits(ax, [el], 2.0)
    _style(ax, "elevation [deg]", "time [s]")
    for k, ax in enumerate(axes):
        _mark_bounds(ax, summary, label=k == 0)
        _legend_right(ax)
    _title(fig, f"Scenario {log.scenario.name}: handle rotation, SEW and scapula angles "
                f"(deviations: axes at least ±{MIN_SPAN_DEG:g} deg)")
    _fixed_layout(fig)
    return fig


def _joint_panel_limits(q_deg, lo: float, hi: float) -> tuple[float, float]:
    """y-range of a joint panel: the trajectory (at least MIN_JOINT_SPAN_DEG wide) plus
    every limit within LIMIT_SHOWN_WITHIN_DEG of it."""
    a, b = float(np.min(q_deg)), float(np.max(q_deg))
    if b - a < MIN_JOINT_SPAN_DEG:
        c = 0.5 * (a + b)
        a, b = c - 0.5 * MIN_JOINT_SPAN_DEG, c + 0.5 * MIN_JOINT_SPAN_DEG
    if a - lo <= LIMIT_SHOWN_WITHIN_DEG:
        a = min(a, lo)
    if hi - b <= LIMIT_SHOWN_WITHIN_DEG:
        b = max(b, hi)
    pad = 0.06 * (b - a)
    return a - pad, b + pad


def figure_joint_angles(log: RunLog, summary: dict | None = None):
    """The eight joint angles [deg] vs time, 4 x 2 panels: the trajectory, its hard stops
    (red dashed) and the solver's safety margin (orange dotted) where they are within
    LIMIT_SHOWN_WITHIN_DEG of the trajectory; every panel title states both limits."""
    fig, axes = _new(4, 2, 8.8, sharex=True)
    lim = log.model.limits
    lower, upper = _DEG(lim.lower), _DEG(lim.upper)
    margin = float(_DEG(lim.margin))
    q = _DEG(log.q)
    for j, ax in enumerate(axes.T.ravel()):  # column-major: joints 1-4 left, 5-8 right
        ax.plot(log.t, q[:, j], color="C0", lw=1.6, label="joint angle")
        lo, hi = _joint_panel_limits(q[:, j], lower[j], upper[j])
        ax.set_ylim(lo, hi)
        for stop, sign in ((lower[j], 1.0), (upper[j], -1.0)):
            if lo <= stop <= hi:
                ax.axhline(stop, color="r", ls="--", lw=1.0, label="hard stop")
            safe = stop + sign * margin
            if lo <= safe <= hi:
                ax.axhline(safe, color="orange", ls=":", lw=1.2,
                           label=f"hard stop less the {margin:g} deg margin")
        _mark_bounds(ax, summary, label=False)
        ax.set_title(f"theta{j + 1} {JOINT_NAMES[j]}: limits {lower[j]:g} to {upper[j]:g} deg",
                     fontsize=_FONT["note"])
        _style(ax, f"theta{j + 1} [deg]")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=_FONT["label"])
    handles, labels = {}, {}
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
            labels[lab] = lab
    for i, t in _bound_times(summary):
        key = f"m{i + 1} at its bound ({t:.2f} s)"
        handles[key] = axes[0, 0].plot([], [], color="purple", ls=":", lw=1.2)[0]
    _title(fig, f"Scenario {log.scenario.name}: joint angles and their limits")
    h = fig.get_size_inches()[1]
    leg = fig.legend(list(handles.values()), list(handles), loc="upper right",
                     bbox_to_anchor=(1.0 - 0.15 / WIDTH_IN, 1.0 - 0.42 / h), ncol=2,
                     fontsize=_FONT["legend"])
    leg_h = leg.get_window_extent(fig.canvas.get_renderer()).height / fig.dpi
    _fixed_layout(fig, top_in=0.42 + leg_h + 0.35, right_in=0.2, hspace=0.32, wspace=0.25)
    return fig


def _label_points(ax, pts: np.ndarray, names: list[str], min_sep: float) -> list:
    """Label 2-D points; points closer than ``min_sep`` share one label ("W, H"). Labels
    are pushed away from the points' centroid. Returns the text artists."""
    groups: list[list[int]] = []
    for k in range(len(names)):
        for g in groups:
            if np.linalg.norm(pts[k] - pts[g[0]]) < min_sep:
                g.append(k)
                break
        else:
            groups.append([k])
    centre = pts.mean(axis=0)
    texts = []
    for g in groups:
        p = pts[g].mean(axis=0)
        d = p - centre
        n = np.linalg.norm(d)
        d = d / n if n > 1e-9 else np.array([0.0, 1.0])
        texts.append(ax.annotate(
            ", ".join(names[k] for k in g), p, xytext=(10 * d[0], 10 * d[1]),
            textcoords="offset points", ha="left" if d[0] >= 0 else "right",
            va="bottom" if d[1] >= 0 else "top", fontsize=_FONT["label"], fontweight="bold",
        ))
    return texts


#: Smallest horizontal extent of a stick-figure view [m] (the views share one scale).
STICK_MIN_SPAN = 0.45
STICK_PAD = 0.06


def figure_stick(log: RunLog, summary: dict | None = None):
    """The arm at the start, at the first bound contact and at the end: front view (x0
    across, z0 up, looking at the person) and side view (forward -y0 across, z0 up, from the
    arm's side). Both views share the z-range and one scale (equal aspect, widths in
    proportion). Points: base B, shoulder S, elbow E, wrist W, handle H."""
    k_contact = first_contact_index(log)
    frames = [(0, "start"), (k_contact, "first bound contact"), (log.n - 1, "end")]
    views = [
        (0, 1.0, "x0 [m]", "front view (looking at the person)"),
        (1, -1.0, "forward (-y0) [m]", "side view (from the arm's side)"),
    ]
    P = log.points[[k for k, _ in frames]]
    z_all = _finite(P[:, :, 2], log.p[:, 2], log.p_cmd[:, 2])
    zlim = (float(z_all.min()) - STICK_PAD, float(z_all.max()) + STICK_PAD)
    hlims = []
    for comp, sign, _, _ in views:
        h = _finite(sign * P[:, :, comp], sign * log.p[:, comp], sign * log.p_cmd[:, comp])
        a, b = float(h.min()) - STICK_PAD, float(h.max()) + STICK_PAD
        if b - a < STICK_MIN_SPAN:
            c = 0.5 * (a + b)
            a, b = c - 0.5 * STICK_MIN_SPAN, c + 0.5 * STICK_MIN_SPAN
        hlims.append((a, b))
    ratios = [b - a for a, b in hlims]
    # height from the common scale: ~7.4 in of axes width for both views, plus the title,
    # axis labels and the legend below
    scale = 7.4 / sum(ratios)
    height = min(max((zlim[1] - zlim[0]) * scale + 2.6, 4.0), 9.0)
    plt = _plt()
    with plt.rc_context(_RC):
        fig = plt.figure(figsize=(WIDTH_IN, height), layout="constrained")
        gs = fig.add_gridspec(2, 2, width_ratios=ratios, height_ratios=[1.0, 0.16])
        axes = [fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])]
        legend_ax = fig.add_subplot(gs[1, :])
    legend_ax.axis("off")
    styles = ["-o", "--s", ":^"]
    for ax, (comp, sign, xlabel, title), (a, b) in zip(axes, views, hlims, strict=True):
        ax.plot(sign * log.p_cmd[:, comp], log.p_cmd[:, 2], color="0.45", lw=1.6, ls="--",
                label="commanded handle path")
        ax.plot(sign * log.p[:, comp], log.p[:, 2], color="k", lw=1.6, label="handle path")
        for c, (k, name) in enumerate(frames):
            pts = log.points[k]
            x, z = sign * pts[:, comp], pts[:, 2]
            ax.plot(x[:2], z[:2], color=f"C{c}", lw=4, alpha=0.45, solid_capstyle="round")
            ax.plot(x[1:], z[1:], styles[c], color=f"C{c}", ms=5, lw=1.8,
                    label=f"{name} (t = {log.t[k]:.2f} s)")
        p0 = log.points[0][[0, 1, 2, 3, 5]]
        _label_points(ax, np.column_stack([sign * p0[:, comp], p0[:, 2]]),
                      ["B", "S", "E", "W", "H"], 0.03)
        ax.set_xlim(a, b)
        ax.set_ylim(*zlim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(title, fontsize=_FONT["note"])
        _style(ax, "z0 (up) [m]", xlabel)
    legend_ax.legend(*axes[1].get_legend_handles_labels(), loc="center", ncol=3,
                     fontsize=_FONT["legend"], frameon=False)
    _title(fig, f"Scenario {log.scenario.name}: the arm at three instants, both views at one "
                "scale\n(B base, S shoulder, E elbow, W wrist, H handle; labels at the start)")
    _shrink_to_content(fig, axes)
    return fig


def _shrink_to_content(fig, axes) -> None:
    """Cut the empty bands that equal-aspect ``axes`` leave above and below themselves: lower
    the figure height by the unused part of their layout box (the layout is recomputed for
    the new height, so twice)."""
    for _ in range(3):
        fig.canvas.draw()
        w, h = fig.get_size_inches()
        slack = min(
            (ax.get_position(original=True).height - ax.get_position().height) * h
            for ax in axes
        )
        if slack < 0.05:
            break
        fig.set_size_inches(w, h - slack)


def figure_variants(main: RunLog, variants: list[tuple[str, RunLog]]):
    """m_2..m_4 of the main run and of each variant, with the bounds and transition
    regions, and the handle's deviation from the commanded path [mm]; four panels."""
    runs = [(f"{main.scenario.name} (chosen reading)", main), *variants]
    fig, axes = _new(4, 1, 9.4, sharex=True)
    axes = axes[:, 0]
    for c, (name, log) in enumerate(runs):
        style = {"color": f"C{c % 10}", "lw": 2.4 if c == 0 else 1.2,
                 "ls": "-" if c < 10 else "--"}
        for r, i in enumerate((1, 2, 3)):
            axes[r].plot(log.t, log.m[:, i], label=name, **style)
        axes[3].plot(log.t, 1e3 * np.linalg.norm(log.p - log.p_cmd, axis=1), label=name,
                     **style)
    for r, i in enumerate((1, 2, 3)):
        b = main.bounds[i]
        if b > 0:
            axes[r].axhline(b, color="r", ls="--", lw=1.0)
            axes[r].axhspan(b, b + main.transition_bounds[i], color="orange", alpha=0.15)
        axes[r].set_ylim(bottom=0.0)
        _style(axes[r], f"m{i + 1} [{MANIPULABILITY_UNITS[i]}]")
    _style(axes[3], "|p - p_cmd| [mm]", "time [s]")
    _legend_right(axes[0], title="reading")
    _title(fig, f"Scenario {main.scenario.name}: m_i under other readings (dashed red: "
                "bound, shaded: transition region)")
    _fixed_layout(fig)
    return fig


def figure_paper_comparison(main: RunLog, compared: list[tuple[str, RunLog]], paper: dict):
    """The chosen reading and the compared ones beside what the paper reports: m2/m2_bar,
    m3/m3_bar (1 = at the bound), the rotation error [deg] and the handle's y deviation from
    the command [mm], with the paper's bound times as vertical lines; four panels."""
    runs = [(f"{main.scenario.name} (chosen reading)", main), *compared]
    fig, axes = _new(4, 1, 9.0, sharex=True)
    axes = axes[:, 0]
    for c, (name, log) in enumerate(runs):
        style = {"color": f"C{c}", "lw": 2.2 if c == 0 else 1.5,
                 "ls": "--" if not log.scenario.solver.reconstruction else "-"}
        for r, i in enumerate((1, 2)):
            b = log.bounds[i]
            if b > 0:
                axes[r].plot(log.t, log.m[:, i] / b, label=name, **style)
        axes[2].plot(log.t, _DEG(log.rotation_error()), label=name, **style)
        axes[3].plot(log.t, 1e3 * (log.p[:, 1] - log.p_cmd[:, 1]), label=name, **style)
    times = paper.get("bound_reached_time") or [None] * 4
    # the paper's times where the paper ties them: task 3's bound to m3 and the rotation
    # error, task 2's to m2 and the y motion
    for task, panels, style in ((2, (1, 2), "-."), (1, (0, 3), "--")):
        t = times[task]
        if t is None:
            continue
        for r in panels:
            axes[r].axvline(t, color="k", lw=1.5, ls=style,
                            label=f"paper: task {task + 1} at its bound (~{t:g} s)")
    for r, i in enumerate((1, 2)):
        ax = axes[r]
        b, w = main.bounds[i], main.transition_bounds[i]
        if b > 0:
            ax.axhline(1.0, color="r", ls="--", lw=1.0)
            ax.axhspan(1.0, 1.0 + w / b, color="orange", alpha=0.15)
        ax.set_ylim(bottom=0.0)
        _style(ax, f"m{i + 1} / m{i + 1}_bar")
    _style(axes[2], "rotation error [deg]")
    _style(axes[3], "py - py_cmd [mm]", "time [s]")
    _legend_right(axes[0], title="reading (dashed: reconstruction off)")
    for ax in axes[1:]:  # the readings once, at the top; here only the paper's time
        handles = [(h, lab) for h, lab in zip(*ax.get_legend_handles_labels(), strict=True)
                   if lab.startswith("paper")]
        _legend_right(ax, handles=[h for h, _ in handles], labels=[lab for _, lab in handles])
    _title(fig, f"Scenario {main.scenario.name}: readings beside the paper (dashed red: "
                "bound; shaded: transition region)")
    _fixed_layout(fig)
    return fig


# --------------------------------------------------------------------------- writers
_BUILDERS = {
    "handle_position.png": figure_handle_position,
    "task_errors.png": figure_task_errors,
    "manipulability.png": figure_manipulability,
    "rotation_sew.png": figure_rotation_sew,
    "joint_angles.png": figure_joint_angles,
    "stick_figure.png": figure_stick,
}
assert list(_BUILDERS) == list(SCENARIO_FIGURES)


def plot_all(log: RunLog, folder: Path, summary: dict | None = None) -> list[Path]:
    """The figures of :data:`SCENARIO_FIGURES` into ``folder``; returns their paths."""
    folder = Path(folder)
    return [_save(build(log, summary), folder / name) for name, build in _BUILDERS.items()]


def plot_variants(main: RunLog, variants: list[tuple[str, RunLog]], path: Path) -> Path:
    """``variants.png`` (:func:`figure_variants`)."""
    return _save(figure_variants(main, variants), path)


def plot_paper_comparison(main: RunLog, compared: list[tuple[str, RunLog]], paper: dict,
                          path: Path) -> Path:
    """``paper_comparison.png`` (:func:`figure_paper_comparison`)."""
    return _save(figure_paper_comparison(main, compared, paper), path)
