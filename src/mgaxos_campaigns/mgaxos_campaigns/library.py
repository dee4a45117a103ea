"""Reliability and safety campaign of the library stack (issue 6, "Library level").

    python -m mgaxos_campaigns.library [--trajectories N] [--wearer-trajectories W]
        [--long-run-seconds S] [--seed K] [--out DIR] [--quick] [--jobs J] [--fuzz-cases F]
        [--quiet]
    python -m mgaxos_campaigns.library --seed K --replay INDEX [--dump-yaml PATH]
    python -m mgaxos_campaigns.library --seed K --wearer-replay INDEX

Four parts, all deterministic given ``--seed`` (wall times aside):

1. **Trajectory campaign** (default 10,000): random straight-line and circular handle
   trajectories of 100-300 control steps at 100 Hz, each run through the full embedded runner
   (:func:`mgaxos_trajectory.sim.runner.run_scenario`: trajectory -> TPIK -> servo simulator).
   Trajectory ``i`` is drawn from its own generator ``numpy.random.default_rng([seed, i])``,
   so any one can be replayed alone (``--replay i``). Families:

   * ``random``: a random start configuration, a random direction or circle;
   * ``boundary``: a fairly straight arm (elbow 6-45 deg) moving outward from the shoulder,
     into and past the workspace boundary (the arm straightens: the SEW task fades out);
   * ``fig4_type2`` / ``fig4_wrist``: through the handle position of the Fig. 4 near-singular
     poses [-17, 0, -15, -58.8, 90, 90, 90, 0] and [-17, 0, -15, -90, 90, 90, 165, 0] deg with
     the scapula, rotation and SEW targets of the pose held (so the arm passes through the
     pose itself): from starts 8 or 16 cm away (found by IK) or from the pose;
   * ``sew_undefined``: a bent arm whose shoulder-wrist line w is close to the SEW reference
     v = -z0 (|l| in [0.04, 0.15]); the handle moves so that the wrist passes under the
     shoulder, where phi is undefined (|l| = 0).

   Random speeds (0.5-50 cm/s), linear or minimum-jerk timing, unbounded constant-velocity
   lines, rotation slerps, SEW and scapula ramps, the scapulohumeral rhythm, tasks switched
   off, step errors at the start, both bound sets (``A``: all 0.02; ``B``: 0 / 0.02 / 0.4 /
   0.02), the priority order default, swapped (position <-> rotation) or permuted, ideal,
   first-order, acceleration-limited and noisy servos.

2. **Long run** (default one simulated hour, 360,000 steps): one long-lived solver, servo and
   command schedule in the runner's loop (sample -> step -> command -> advance, the loop of
   ``run_scenario`` with O(1) memory instead of its preallocated log): random moves within
   reach (to the task values of a random configuration) and out of it, circles, holds, extreme
   but valid commands, garbage commands that must be refused, tasks switched off, solver
   reconfigurations (bound set, priority). Measures drift of held tasks, RSS over the run and
   the step time per window (10 minutes for a one-hour run, else a sixth of the run).

3. **Generator fuzzing**: random and degenerate parameters for every trajectory primitive
   (including :class:`CircularMove`), random compositions, mutations of the shipped scenario
   files (garbage values, deleted and unknown keys, bad quaternions) and random YAML text.

4. **Wearer campaign** (default 500; issue 23): the person inside the arm drives it, in
   closed loop: simulated wearer -> wearer mode (admittance through the TPIK) -> servo, a
   few simulated seconds at 100 Hz each. Case ``i`` is drawn from ``default_rng([seed,
   i])`` (``--wearer-replay i``): random starts, random reachable reaches and holds,
   hand-to-mouth and overhead reaches, pushes into the workspace boundary and past the
   arm's reach, reaches ending at or passing through the Fig. 4 near-singular poses' handle
   positions, pushes into wall fixtures; random cuff stiffness (1-10 kN/m per cuff),
   fitting error, sensor noise, bias and lag, servo lag 0-20 ms (the solver told it), bound
   sets A and B, default and swapped priorities (:mod:`.wearer_cases`). Checked with the
   same per-step definitions as the commanded trajectories, plus contact with a hard stop;
   the lowest port energy, the largest passivity damping factor, wall penetration and the
   arm's largest distance from the wearer's cuffs are recorded (:mod:`.wearer_trajectories`).

Writes ``DIR/campaign.json`` and ``DIR/campaign.md``. Exit status 0 when nothing was found,
1 when a violation was found, 2 for a bad command line. The console script ``mgaxos-campaign`` is
this module's :func:`main`.

The definitions of the violations (per control step) are in the docstring of
:mod:`mgaxos_campaigns.monitor`; the parts live in ``cases`` (case generation),
``trajectories`` (running and aggregating the cases), ``long_run``, ``fuzz`` and ``report``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mgaxos_kinematics import _compiled
from mgaxos_kinematics.tasks import TASK_NAMES

from . import monitor
from .cases import make_case
from .common import _model
from .fuzz import fuzz_generator
from .long_run import run_long
from .report import _jsonable, write_outputs
from .trajectories import run_case, run_trajectory_campaign
from .wearer_cases import make_wearer_case
from .wearer_trajectories import run_wearer_campaign, run_wearer_case

__all__ = ["main", "replay", "replay_wearer"]


def replay(seed: int, index: int, dump_yaml: str | None = None, out=print) -> dict:
    """Run one trajectory again and print what it is and what was found."""
    model = _model()
    spec = make_case(seed, index, model)
    res = run_case(spec, model, keep_log=True)
    log = res.pop("log", None)
    out(f"trajectory {index} (seed {seed}): {spec.family} {spec.shape}, bounds "
        f"{spec.bound_set}, priority {spec.raw['solver']['priority']}, servo {spec.servo_kind}, "
        f"{spec.steps} steps")
    out(f"  start q [deg] = {np.round(np.degrees(spec.q0), 4).tolist()}")
    out(f"  tasks = {json.dumps(_jsonable(spec.raw['tasks']))}")
    if spec.circle:
        out(f"  circle = {json.dumps(_jsonable(spec.circle))}")
    out(f"  notes = {json.dumps(_jsonable(spec.notes))}")
    out(f"  violations = {res['violations']}")
    for k, v in res["first"].items():
        out(f"  first {k}: step {v['step']} (t = {v['t']} s): {v['detail']}")
    out(f"  worst m/m_bar (armed) = {res['worst_ratio']} at steps {res['worst_ratio_step']}")
    out(f"  coverage = {res['coverage']}")
    if log is not None and res["worst_ratio_step"]:
        for i, k in enumerate(res["worst_ratio_step"]):
            if k is None:
                continue
            out(f"  at the worst step of {TASK_NAMES[i]} (k = {k}): q [deg] = "
                f"{np.round(np.degrees(log.q_meas[k]), 4).tolist()}, m = "
                f"{np.round(log.m[k], 5).tolist()}, weights = "
                f"{np.round(log.weights[k], 4).tolist()}")
    if dump_yaml:
        import yaml

        raw = _jsonable(spec.raw)
        text = yaml.safe_dump(raw, sort_keys=False)
        if spec.circle:
            text = ("# NOTE: this trajectory's position follows a circle, which the scenario "
                    "format cannot express;\n# the file holds the position instead. circle: "
                    f"{json.dumps(_jsonable(spec.circle))}\n") + text
        Path(dump_yaml).write_text(text, encoding="utf-8")
        out(f"  wrote {dump_yaml} (mgaxos-sim --scenario {dump_yaml} --no-bag runs it)")
    return res


def replay_wearer(seed: int, index: int, out=print) -> dict:
    """Run one wearer case again and print what it is and what was found."""
    model = _model()
    spec = make_wearer_case(seed, index, model)
    res = run_wearer_case(spec, model, keep_log=True)
    log = res.pop("log", None)
    d = spec.describe()
    out(f"wearer case {index} (seed {seed}): {spec.family} {spec.variant}, bounds "
        f"{spec.bound_set}, priority {spec.priority_kind}, scapula {spec.scapula_mode}, servo "
        f"lag {1e3 * spec.servo_lag:.1f} ms, {spec.steps} steps")
    out(f"  start q [deg] = {d['q0_deg']}")
    out(f"  intention = {json.dumps(_jsonable(d['intention']))}")
    out(f"  fitting error [mm] = {d['length_error_mm']}; couplings = "
        f"{json.dumps(_jsonable(d['couplings']))}")
    out(f"  sensor effects = {json.dumps(_jsonable(d['effects']))}; servo = "
        f"{json.dumps(_jsonable(d['servo']))}")
    out(f"  fixtures = {json.dumps(_jsonable(d['fixtures']))}; notes = "
        f"{json.dumps(_jsonable(d['notes']))}")
    out(f"  violations = {res['violations']}")
    for k, v in res["first"].items():
        out(f"  first {k}: step {v['step']} (t = {v['t']} s): {v['detail']}")
    out(f"  worst m/m_bar (armed) = {res['worst_ratio']} at steps {res['worst_ratio_step']}")
    out(f"  figures = {json.dumps(_jsonable(res.get('figures', {})))}")
    out(f"  coverage = {res['coverage']}")
    if log is not None:
        for i, k in enumerate(res["worst_ratio_step"]):
            if k is not None:
                out(f"  at the worst step of {TASK_NAMES[i]} (k = {k}): q [deg] = "
                    f"{np.round(np.degrees(log['q_meas'][k]), 4).tolist()}, m = "
                    f"{np.round(log['m'][k], 5).tolist()}, weights = "
                    f"{np.round(log['weights'][k], 4).tolist()}, cuff forces [N] = "
                    f"{np.round(log['force'][k], 2).tolist()}")
    return res


def _count(minimum: int):
    """argparse type: an integer >= ``minimum`` (argparse names the option in its error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def _seconds(text: str) -> float:
    """argparse type: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mgaxos-campaign",
        description="Randomized safety campaign of the MGAXOS library stack: random "
                    "trajectories through the embedded runner, a long run and generator "
                    "fuzzing; writes campaign.json and campaign.md.",
    )
    p.add_argument("--trajectories", type=_count(0), default=None,
                   help="random trajectories (default 10000; --quick: 400)")
    p.add_argument("--wearer-trajectories", type=_count(0), default=None,
                   help="wearer-driven cases (default 500; --quick: 60)")
    p.add_argument("--long-run-seconds", type=_seconds, default=None,
                   help="simulated seconds of the long run (default 3600; --quick: 300)")
    p.add_argument("--fuzz-cases", type=_count(0), default=None,
                   help="generator fuzzing cases (default 5000; --quick: 1000)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--out", default="results/campaign", help="output directory")
    p.add_argument("--quick", action="store_true",
                   help="a short version: 400 trajectories, 60 wearer cases, a 300 s long "
                        "run, 1000 fuzzing cases (3-5 min on 2 cores without the wearer "
                        "cases: 182 s and 308 s measured, the machine loaded; the default "
                        "run took 10.8 min with --jobs 2, before the wearer part)")
    p.add_argument("--jobs", type=_count(1), default=None,
                   help="worker processes for the trajectories (default: min(2, CPUs))")
    p.add_argument("--replay", type=_count(0), default=None, metavar="INDEX",
                   help="run trajectory INDEX of --seed alone and print its details")
    p.add_argument("--wearer-replay", type=_count(0), default=None, metavar="INDEX",
                   help="run wearer case INDEX of --seed alone and print its details")
    p.add_argument("--dump-yaml", default=None, metavar="PATH",
                   help="with --replay: write the trajectory's scenario file")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    if args.replay is not None:
        res = replay(args.seed, args.replay, args.dump_yaml)
        return 1 if any(res["violations"].values()) else 0
    if args.wearer_replay is not None:
        res = replay_wearer(args.seed, args.wearer_replay)
        return 1 if any(res["violations"].values()) else 0
    n = args.trajectories if args.trajectories is not None else (400 if args.quick else 10_000)
    secs = (args.long_run_seconds if args.long_run_seconds is not None
            else (300.0 if args.quick else 3600.0))
    nw = (args.wearer_trajectories if args.wearer_trajectories is not None
          else (60 if args.quick else 500))
    fz = args.fuzz_cases if args.fuzz_cases is not None else (1000 if args.quick else 5000)
    jobs = args.jobs if args.jobs is not None else max(1, min(2, os.cpu_count() or 1))
    say = (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))
    t0 = time.perf_counter()
    result: dict[str, Any] = {
        "meta": {
            "seed": args.seed, "jobs": jobs, "python": f"Python {platform.python_version()}",
            "numpy": np.__version__, "compiled": bool(_compiled.AVAILABLE),
            "platform": platform.platform(), "cpus": os.cpu_count(),
            "command": "python -m mgaxos_campaigns.library " + " ".join(
                argv if argv is not None else sys.argv[1:]),
            "definitions": (monitor.__doc__.split("Definitions", 1)[1].strip()
                            if monitor.__doc__ else ""),
        }
    }
    if n:
        say(f"[campaign] {n} trajectories, seed {args.seed}, {jobs} process(es)")
        result["trajectories"] = run_trajectory_campaign(n, args.seed, jobs, say)
    if nw:
        say(f"[wearer] {nw} wearer-driven cases, seed {args.seed}, {jobs} process(es)")
        result["wearer"] = run_wearer_campaign(nw, args.seed, jobs, say)
    if secs:
        say(f"[long run] {secs:g} s simulated")
        result["long_run"] = run_long(secs, args.seed, progress=say)
    if fz:
        say(f"[fuzz] {fz} cases")
        result["fuzz"] = fuzz_generator(fz, args.seed)
    result["meta"]["wall_time_s"] = time.perf_counter() - t0
    pj, pm = write_outputs(result, args.out)
    total = sum(sum(result[k]["violations"].values())
                for k in ("trajectories", "wearer", "long_run", "fuzz") if k in result)
    say(f"[campaign] done in {result['meta']['wall_time_s']:.0f} s: {total} violations; "
        f"wrote {pj} and {pm}")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
