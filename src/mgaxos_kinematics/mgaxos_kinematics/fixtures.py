"""Virtual fixtures the wearer feels at the handle (the paper's mixed reality with haptics).

Three kinds, in the base frame 0, acting on the handle position task (task 2) through the
same hierarchy, reconstruction and anti-windup as the wearer's own force:

* **wall**: the half-space n . (p - point) < 0 that the handle may not enter (n, the unit
  normal, points to the free side). Rendered as a constraint on the task's admittance: the
  handle's approach speed toward the plane is limited to its distance over ``approach_time``
  (a discrete-time barrier: the distance shrinks by at most dt / approach_time of itself per
  period, so the plane is never crossed by the command), inside it the task is pushed out at
  the same rate, and the target is kept on the free side. The blocked task is held (re-
  anchored), so the wall never winds up: pulling away moves at once.
* **guidance**: a polyline (two or more points) the handle is drawn to and free along: a
  spring-damper force perpendicular to the nearest segment, none along it.
* **slow zone**: a sphere inside which the handle speed is capped at ``max_speed``.

A file (YAML) lists them under ``fixtures:``::

    fixtures:
      - {type: wall, point: [0, -0.45, 0], normal: [0, 1, 0]}
      - {type: guidance, points: [[-0.3, -0.4, -0.2], [-0.3, -0.4, 0.0]], stiffness: 300,
         damping: 20}
      - {type: slow_zone, center: [-0.3, -0.4, -0.3], radius: 0.05, max_speed: 0.05}

Everything is checked when loaded; a refusal names the entry and the field
(``fixtures[1].points[0] must be 3 finite numbers``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "FixtureError",
    "Fixtures",
    "GuidancePath",
    "SlowZone",
    "Wall",
    "fixtures_from_dict",
    "load_fixtures",
]

#: Fixtures lie within this distance of the base origin [m] (an arm's reach, generously).
MAX_FIXTURE_DISTANCE = 2.0
#: Guidance stiffness [N/m] and damping [N s/m] above these are refused (a fixture is felt
#: through the admittance, not rendered as a rigid contact).
MAX_GUIDANCE_STIFFNESS = 5000.0
MAX_GUIDANCE_DAMPING = 500.0


class FixtureError(ValueError):
    """A fixture description is invalid; the message names the entry and the field."""


def _vec(value, where: str) -> np.ndarray:
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise FixtureError(f"{where} must be 3 finite numbers, got {value!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise FixtureError(f"{where} must be 3 finite numbers, got {value!r}")
    if np.linalg.norm(v) > MAX_FIXTURE_DISTANCE:
        raise FixtureError(f"{where} lies {np.linalg.norm(v):.2f} m from the base, beyond "
                           f"{MAX_FIXTURE_DISTANCE} m")
    return v


def _num(value, where: str, low: float, high: float = math.inf, strict: bool = True) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise FixtureError(f"{where} must be a number, got {value!r}") from None
    ok = (x > low if strict else x >= low) and x <= high and math.isfinite(x)
    if not ok:
        raise FixtureError(f"{where} must be {'>' if strict else '>='} {low:g}"
                           + (f" and <= {high:g}" if math.isfinite(high) else "")
                           + f", got {value!r}")
    return x


@dataclass(frozen=True)
class Wall:
    """Half-space n . (p - point) < 0 the handle may not enter [m]; n unit, to the free side.

    Attributes:
        approach_time: time constant [s] of the barrier (>= 2 control periods is sensible).
    """

    point: np.ndarray
    normal: np.ndarray
    approach_time: float = 0.05
    name: str = "wall"

    def distance(self, p: np.ndarray) -> float:
        """Signed distance of ``p`` [m] from the plane (> 0 on the free side)."""
        return float(self.normal @ (p - self.point))


@dataclass(frozen=True)
class GuidancePath:
    """A polyline (n >= 2 points [m]) drawing the handle with ``stiffness`` [N/m] and
    ``damping`` [N s/m] perpendicular to it, within ``reach`` [m] of it."""

    points: np.ndarray
    stiffness: float = 300.0
    damping: float = 20.0
    reach: float = 0.1
    name: str = "guidance"

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nearest point on the polyline, unit tangent there) to ``p``."""
        a, b = self.points[:-1], self.points[1:]
        d = b - a
        s = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        c = a + s[:, None] * d
        k = int(np.argmin(np.einsum("ij,ij->i", p - c, p - c)))
        return c[k], d[k] / np.linalg.norm(d[k])


@dataclass(frozen=True)
class SlowZone:
    """A sphere (``center`` [m], ``radius`` [m]) where the handle speed is at most
    ``max_speed`` [m/s]."""

    center: np.ndarray
    radius: float
    max_speed: float
    name: str = "slow_zone"


@dataclass(frozen=True)
class Fixtures:
    """The fixtures of one scene."""

    walls: tuple[Wall, ...] = ()
    paths: tuple[GuidancePath, ...] = ()
    zones: tuple[SlowZone, ...] = ()
    names: tuple[str, ...] = field(default=())

    def __bool__(self) -> bool:
        return bool(self.walls or self.paths or self.zones)

    def guidance_force(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Force [N] on the handle task at position ``p`` [m], velocity ``v`` [m/s]."""
        f = np.zeros(3)
        for g in self.paths:
            c, t = g.nearest(p)
            r = c - p
            if r @ r > g.reach * g.reach:
                continue
            v_perp = v - (v @ t) * t
            f += g.stiffness * (r - (r @ t) * t) - g.damping * v_perp
        return f

    def speed_cap(self, p: np.ndarray) -> float:
        """The handle speed cap [m/s] at ``p`` (inf outside every slow zone)."""
        cap = math.inf
        for z in self.zones:
            if float((p - z.center) @ (p - z.center)) <= z.radius * z.radius:
                cap = min(cap, z.max_speed)
        return cap

    def constrain(self, p: np.ndarray, target: np.ndarray, v: np.ndarray,
                  coasting: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """The handle target and rate kept out of every wall.

        Args:
            p: measured handle position [m]; target: the task's target [m]; v: its rate [m/s].
            coasting: how far [m] the handle still travels if commanded to stop now (a
                lagging servo's carried motion): the barrier measures from where it stops.

        Returns:
            (target, rate, blocked): blocked when a wall took something away.
        """
        blocked = False
        stop = p if coasting is None else p + coasting
        for w in self.walls:
            n = w.normal
            d = min(w.distance(p), w.distance(stop))
            # the normal rate may not be below -d / T: approach slows as it nears the plane,
            # and inside it (d < 0) the rate is pushed out
            vmin = -d / w.approach_time
            vn = float(n @ v)
            if vn < vmin:
                v = v + (vmin - vn) * n
                blocked = True
            dt_ = float(n @ (target - w.point))
            if dt_ < 0.0:
                target = target - dt_ * n
                blocked = True
        return target, v, blocked


def fixtures_from_dict(data) -> Fixtures:
    """Fixtures from ``{"fixtures": [...]}`` or the list itself (see the module docstring).

    Raises:
        FixtureError: naming the entry and the field.
    """
    if isinstance(data, dict):
        unknown = set(data) - {"fixtures"}
        if unknown:
            raise FixtureError(f"unknown keys {sorted(unknown)} (expected: fixtures)")
        data = data.get("fixtures", [])
    if data is None:
        data = []
    if not isinstance(data, (list, tuple)):
        raise FixtureError(f"fixtures must be a list, got {type(data).__name__}")
    walls, paths, zones, names = [], [], [], []
    for i, entry in enumerate(data):
        where = f"fixtures[{i}]"
        if not isinstance(entry, dict):
            raise FixtureError(f"{where} must be a mapping, got {entry!r}")
        kind = entry.get("type")
        keys = {"wall": {"point", "normal", "approach_time"},
                "guidance": {"points", "stiffness", "damping", "reach"},
                "slow_zone": {"center", "radius", "max_speed"}}
        if kind not in keys:
            raise FixtureError(f"{where}.type must be one of {sorted(keys)}, got {kind!r}")
        unknown = set(entry) - keys[kind] - {"type", "name"}
        if unknown:
            raise FixtureError(f"{where}: unknown keys {sorted(unknown)} for a {kind}")
        name = str(entry.get("name", f"{kind}{i}"))
        names.append(name)
        if kind == "wall":
            try:
                n = np.array(entry.get("normal"), dtype=float).reshape(-1)
            except (TypeError, ValueError):
                n = np.zeros(0)
            if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) < 1e-9:
                raise FixtureError(f"{where}.normal must be 3 finite numbers, not all 0, "
                                   f"got {entry.get('normal')!r}")
            walls.append(Wall(_vec(entry.get("point"), f"{where}.point"),
                              n / np.linalg.norm(n),
                              _num(entry.get("approach_time", 0.05),
                                   f"{where}.approach_time", 0.0, 10.0), name))
        elif kind == "guidance":
            pts = entry.get("points")
            if not isinstance(pts, (list, tuple)) or len(pts) < 2:
                raise FixtureError(f"{where}.points must list at least 2 points")
            P = np.array([_vec(p, f"{where}.points[{k}]") for k, p in enumerate(pts)])
            seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
            if (seg < 1e-6).any():
                k = int(np.flatnonzero(seg < 1e-6)[0])
                raise FixtureError(f"{where}.points[{k}] and [{k + 1}] coincide")
            paths.append(GuidancePath(
                P, _num(entry.get("stiffness", 300.0), f"{where}.stiffness", 0.0,
                        MAX_GUIDANCE_STIFFNESS, strict=False),
                _num(entry.get("damping", 20.0), f"{where}.damping", 0.0,
                     MAX_GUIDANCE_DAMPING, strict=False),
                _num(entry.get("reach", 0.1), f"{where}.reach", 0.0, 1.0), name))
        else:
            zones.append(SlowZone(_vec(entry.get("center"), f"{where}.center"),
                                  _num(entry.get("radius"), f"{where}.radius", 0.0, 1.0),
                                  _num(entry.get("max_speed"), f"{where}.max_speed",
                                       0.0, 2.0), name))
    return Fixtures(tuple(walls), tuple(paths), tuple(zones), tuple(names))


def load_fixtures(path: str | Path) -> Fixtures:
    """Fixtures from a YAML file (see the module docstring).

    Raises:
        FixtureError: an unreadable or malformed file, naming it and the field.
    """
    import yaml  # only here: the library needs it for fixture files alone

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FixtureError(f"{path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise FixtureError(f"{path}: not valid YAML: {exc}") from None
    try:
        return fixtures_from_dict(data)
    except FixtureError as exc:
        raise FixtureError(f"{path}: {exc}") from None
