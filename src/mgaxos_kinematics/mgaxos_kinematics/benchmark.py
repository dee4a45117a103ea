"""Benchmark of one control step, beside pink's QP step and pinocchio + DLS, in one run.

    python -m mgaxos_kinematics.benchmark [--steps N] [--rounds R] [--json FILE] [--site DIR]
                                          [--warmup N] [--numpy-only]

Every case drives the same closed-loop line (Section VII-A style: the handle moves forward at
5 cm/s into the workspace boundary, restarting every 6 s, so free, transition and
reconstructing steps all occur) from the same start, and every step call is timed with
perf_counter_ns. The cases run in interleaved rounds (R rounds of N/R steps each, in turn), so
that the machine's load, which varies on a shared 2-core host, weighs on all of them alike:

- ``tpik``: this project's TpikSolver.step (4 tasks, projected manipulabilities and their
  gradients, reconstruction, joint and velocity limits), with the numba kernels, and
  ``tpik numpy`` on the numpy path alone (MGAXOS_NO_NUMBA=1's code);
- ``dls``: the project's DLS baseline (damped inverse of the stacked 8x8 Jacobian);
- ``wearer``: the wearer mode's full step (WearerController.step: the three sensor wrenches
  validated, the sensor stage, the task forces, the admittance, then the same TpikSolver
  step), the wearer pulling the handle along the same line through a 3 kN/m spring at the
  handle with small forces at the cuffs; ``wearer numpy`` on the numpy path. A twin
  TpikSolver steps on the very configurations and targets of each wearer step (timed apart,
  its state fed the same sequence, so the same free, transition and reconstructing steps):
  the ratio of the two is the cost of the admittance stage (the issue's budget: 1.2);
- ``pink``: pink's QP step (github stephane-caron/pink, PyPI ``pin-pink``) on the same arm,
  its model built from this project's URDF (urdf.py): a 6-D frame task on the handle plus a
  posture task, position and velocity limits, solved by daqp; the time of one step is
  Configuration.update(q) + set_target + solve_ik;
- ``pin+dls``: pinocchio's frame Jacobian and a 6x6 damped least-squares solve.

pink, daqp and pinocchio are optional (never dependencies of this project): without them the
benchmark says so and times the project's cases. scripts/bench_env.sh installs them outside
the repository; ``--site DIR`` adds that site-packages directory (with its .pth files) to the
interpreter the benchmark runs on, so that pink is timed on the very interpreter measured.
Prints the interpreter, numpy and numba versions, the load average before and after, per case
the median / p99 / max, and the ratio to pink.
A figure, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import site
import sys
import time
import warnings
from dataclasses import replace

import numpy as np

from . import _compiled, so3
from .dh import READY_POSE, LinkLengths
from .dls import DlsSolver
from .model import ExoskeletonModel
from .sensors import sensor_kinematics
from .tpik import TaskTargets, TpikConfig, TpikSolver
from .wearer import WearerController

#: Steps of one pass along the line before it restarts from READY_POSE.
LINE_STEPS = 600
SPEED = np.array([0.0, -0.05, 0.0])  # 5 cm/s forward: reaches the boundary after ~2 s


def _paper_model(compiled: bool) -> ExoskeletonModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths.paper_simulation(), allow_out_of_range=True,
                                compiled=compiled)


class _Line:
    """The commanded line and a case's own closed-loop state along it."""

    def __init__(self, model: ExoskeletonModel, dt: float) -> None:
        q = READY_POSE.copy()
        fk = model.forward(q)
        self.base = TaskTargets(scapula=q[0], handle_position=fk.handle_position,
                                handle_rotation=fk.handle_rotation, sew_angle=model.sew_angle(q))
        self.dt = dt
        self.k = 0
        self.q = q

    def next_targets(self) -> TaskTargets:
        if self.k % LINE_STEPS == 0:
            self.q = READY_POSE.copy()
        p = self.base.handle_position + SPEED * (self.k % LINE_STEPS) * self.dt
        self.k += 1
        return replace(self.base, handle_position=p, handle_linear_velocity=SPEED)


class _SolverCase:
    """A project solver (TpikSolver or DlsSolver) stepping along the line."""

    def __init__(self, solver, model: ExoskeletonModel) -> None:
        self.solver = solver
        self.line = _Line(model, solver.config.dt)
        self.reconstructing = 0
        self.steps = 0

    def run(self, n: int, out: list[float]) -> None:
        line, solver = self.line, self.solver
        for _ in range(n):
            targets = line.next_targets()
            t0 = time.perf_counter_ns()
            res = solver.step(line.q, targets)
            out.append((time.perf_counter_ns() - t0) * 1e-3)
            self.reconstructing += bool(res.reconstructing.any())
            self.steps += 1
            line.q = line.q + res.joint_velocities * line.dt

    def extra(self) -> dict:
        return {"reconstructing_fraction": self.reconstructing / max(self.steps, 1)}


class _WearerCase:
    """The wearer mode pulled along the line: a 3 kN/m spring from the line's point to the
    handle sensor (saturated at 40 N), 1-2 N at the cuffs."""

    STIFFNESS, MAX_FORCE = 3000.0, 40.0
    CUFFS = np.array([[0.5, -1.0, 1.5], [-1.0, 0.5, 1.0]])

    def __init__(self, model: ExoskeletonModel, cfg: TpikConfig) -> None:
        self.model = model
        self.controller = WearerController(model, TpikSolver(model, cfg))
        self.twin = TpikSolver(model, cfg)
        self.line = _Line(model, cfg.dt)
        self.qd = np.zeros(8)
        self.stage: list[float] = []
        self.tpik: list[float] = []
        self._pending: tuple | None = None

    def _wrenches(self, q, goal) -> np.ndarray:
        sk = sensor_kinematics(self.model, q=q)
        f = self.STIFFNESS * (goal - sk.positions[2])
        n = float(np.linalg.norm(f))
        if n > self.MAX_FORCE:
            f *= self.MAX_FORCE / n
        w = np.zeros((3, 6))
        w[:2, :3] = self.CUFFS
        w[2, :3] = sk.rotations[2].T @ f
        return w

    def run(self, n: int, out: list[float]) -> None:
        line, ctl = self.line, self.controller
        for _ in range(n):
            if line.k % LINE_STEPS == 0:
                self._twin_step()  # the pass's last step, before the restart
                ctl.reset()
                self.qd = np.zeros(8)
            w = self._wrenches(line.q, line.next_targets().handle_position)
            t0 = time.perf_counter_ns()
            res = ctl.step(line.q, self.qd, w)
            out.append((time.perf_counter_ns() - t0) * 1e-3)
            # the twin steps on this step's (q, targets) one step later, just before the next
            # wearer step: each of the two runs right after the other, neither on caches the
            # other just warmed with the same data
            self._twin_step()
            self._pending = (line.q, res.targets, res.joint_velocities)
            self.stage.append(res.stage_time * 1e6)
            self.qd = res.joint_velocities
            line.q = line.q + self.qd * line.dt

    def _twin_step(self) -> None:
        if self._pending is None:
            return
        q, targets, qd = self._pending
        self._pending = None
        t0 = time.perf_counter_ns()
        twin = self.twin.step(q, targets)
        self.tpik.append((time.perf_counter_ns() - t0) * 1e-3)
        if not np.array_equal(twin.joint_velocities, qd):
            raise AssertionError("the twin solver left the wearer's sequence")

    def extra(self) -> dict:
        return {"stage_median_us": float(np.median(self.stage)) if self.stage else None,
                "tpik_same_steps": _stats(self.tpik) if self.tpik else None}


class _PinkCase:
    """pink's QP step on the same arm: frame task on the handle + posture, limits, daqp."""

    def __init__(self, model: ExoskeletonModel, dt: float) -> None:
        import pink  # noqa: F401  (optional, see the module docstring)
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask

        from .urdf import HANDLE_LINK, build_urdf

        self.pin, self.pink = pin, sys.modules["pink"]
        self.model = pin.buildModelFromXML(build_urdf(model.lengths, allow_out_of_range=True))
        self.data = self.model.createData()
        self.line = _Line(model, dt)
        self.frame = HANDLE_LINK
        gain = TpikConfig().gain * dt  # the project's K dt: the same closed loop per step
        self.task = FrameTask(HANDLE_LINK, position_cost=1.0, orientation_cost=1.0, gain=gain)
        self.posture = PostureTask(cost=1e-3)
        self.posture.set_target(READY_POSE.copy())
        self.limits = [ConfigurationLimit(self.model), VelocityLimit(self.model)]
        self.configuration = self.pink.Configuration(self.model, self.data, READY_POSE.copy())
        self.tasks = [self.task, self.posture]

    def run(self, n: int, out: list[float]) -> None:
        pin, line, cfg = self.pin, self.line, self.configuration
        solve_ik = self.pink.solve_ik
        for _ in range(n):
            t = line.next_targets()
            target = pin.SE3(t.handle_rotation, t.handle_position)
            t0 = time.perf_counter_ns()
            cfg.update(line.q)
            self.task.set_target(target)
            v = solve_ik(cfg, self.tasks, line.dt, solver="daqp", limits=self.limits,
                         safety_break=False)
            out.append((time.perf_counter_ns() - t0) * 1e-3)
            line.q = line.q + v * line.dt

    def extra(self) -> dict:
        return {"pink": getattr(self.pink, "__version__", "?"), "pinocchio": self.pin.__version__}


class _PinDlsCase(_PinkCase):
    """pinocchio's frame Jacobian of the handle and a 6x6 damped least-squares step."""

    DAMPING = 1e-3

    def run(self, n: int, out: list[float]) -> None:
        pin, line, model, data = self.pin, self.line, self.model, self.data
        fid = model.getFrameId(self.frame)
        rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        K = TpikConfig().gain
        eye = self.DAMPING**2 * np.eye(6)
        for _ in range(n):
            t = line.next_targets()
            t0 = time.perf_counter_ns()
            J = pin.computeFrameJacobian(model, data, line.q, fid, rf)
            pin.updateFramePlacement(model, data, fid)
            M = data.oMf[fid]
            v = t.handle_linear_velocity + K * (t.handle_position - M.translation)
            twist = np.concatenate((v, K * so3.log(t.handle_rotation @ M.rotation.T)))
            qd = J.T @ np.linalg.solve(J @ J.T + eye, twist)
            out.append((time.perf_counter_ns() - t0) * 1e-3)
            line.q = line.q + qd * line.dt


def _stats(times) -> dict[str, float]:
    t = np.asarray(times)
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
            "max_us": float(t.max()), "mean_us": float(t.mean())}


def _cases(numpy_only: bool) -> tuple[dict, list[str]]:
    cfg = TpikConfig()
    cases: dict = {}
    notes: list[str] = []
    numpy_model = _paper_model(compiled=False)
    if _compiled.AVAILABLE and not numpy_only:
        model = _paper_model(compiled=True)
        cases["tpik"] = _SolverCase(TpikSolver(model, cfg), model)
    else:
        notes.append(f"compiled kernels: not available ({_compiled.UNAVAILABLE_REASON})"
                     if not _compiled.AVAILABLE else "compiled kernels: off (--numpy-only)")
    cases["tpik numpy"] = _SolverCase(TpikSolver(numpy_model, cfg), numpy_model)
    if "tpik" in cases:
        cases["wearer"] = _WearerCase(cases["tpik"].solver.model, cfg)
    cases["wearer numpy"] = _WearerCase(numpy_model, cfg)
    dls_model = numpy_model if "tpik" not in cases else cases["tpik"].solver.model
    cases["dls"] = _SolverCase(DlsSolver(dls_model, cfg), dls_model)
    try:
        cases["pink"] = _PinkCase(numpy_model, cfg.dt)
        cases["pin+dls"] = _PinDlsCase(numpy_model, cfg.dt)
    except ImportError as exc:
        notes.append(f"pink not timed: {exc} (install pin-pink, daqp and pin outside the "
                     "repository: bash scripts/bench_env.sh)")
    return cases, notes


def _versions() -> dict:
    try:
        import numba
        numba_version = numba.__version__
    except ImportError:
        numba_version = None
    return {"interpreter": sys.executable, "python": sys.version.split()[0],
            "numpy": np.__version__, "numba": numba_version, "machine": platform.machine(),
            "compiled_kernels": _compiled.AVAILABLE}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000, help="timed steps per case")
    ap.add_argument("--rounds", type=int, default=20, help="interleaved rounds")
    ap.add_argument("--warmup", type=int, default=200, help="untimed steps per case first")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--numpy-only", action="store_true", help="do not time the numba kernels")
    ap.add_argument("--site", action="append", default=[],
                    help="a site-packages directory with pink (from scripts/bench_env.sh)")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.rounds < 1 or args.warmup < 0:
        ap.error("--steps and --rounds must be >= 1, --warmup >= 0")
    for directory in args.site:
        if not os.path.isdir(directory):
            ap.error(f"--site {directory}: not a directory")
        site.addsitedir(directory)  # appended: the interpreter's own numpy stays first
    cases, notes = _cases(args.numpy_only)
    for case in cases.values():  # warm-up: JIT compilation or cache load, first-call costs
        case.run(args.warmup, [])
    report: dict = {**_versions(), "steps": args.steps, "rounds": args.rounds,
                    "load_before": os.getloadavg()}
    times: dict[str, list[float]] = {name: [] for name in cases}
    per_round = max(1, args.steps // args.rounds)
    for _ in range(args.rounds):
        for name, case in cases.items():
            case.run(per_round, times[name])
    report["load_after"] = os.getloadavg()
    for name, case in cases.items():
        report[name] = {**_stats(times[name]), **case.extra()}
    pink = report.get("pink", {}).get("median_us")
    print(f"MGAXOS control step: {report['interpreter']} (Python {report['python']}), numpy "
          f"{report['numpy']}, numba {report['numba'] or 'not installed'}, "
          f"compiled kernels {'on' if report['compiled_kernels'] else 'off'}")
    print(f"{per_round * args.rounds} steps per case in {args.rounds} interleaved rounds; "
          "load average (1, 5, 15 min) before "
          + ", ".join(f"{x:.2f}" for x in report["load_before"]) + "; after "
          + ", ".join(f"{x:.2f}" for x in report["load_after"]))
    for note in notes:
        print(note)
    for wearer in ("wearer", "wearer numpy"):
        if wearer in report:
            r = report[wearer]
            same = r["tpik_same_steps"]
            r["ratio_to_tpik_median"] = r["median_us"] / same["median_us"]
            r["ratio_to_tpik_mean"] = r["mean_us"] / same["mean_us"]
            print(f"{wearer}: {r['ratio_to_tpik_median']:.2f}x (median; mean "
                  f"{r['ratio_to_tpik_mean']:.2f}x) the TPIK step alone on the same steps "
                  f"({same['median_us']:.1f} us median); the wearer stage "
                  f"{r['stage_median_us']:.1f} us median")
    print(f"{'case':12s} {'median':>10s} {'p99':>10s} {'max':>10s} {'x pink':>7s}")
    for name in cases:
        r = report[name]
        ratio = f"{r['median_us'] / pink:7.2f}" if pink else "      -"
        if pink:
            r["ratio_to_pink_median"] = r["median_us"] / pink
        print(f"{name:12s} {r['median_us']:8.1f}us {r['p99_us']:8.1f}us {r['max_us']:8.1f}us "
              f"{ratio}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
