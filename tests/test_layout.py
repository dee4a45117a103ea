"""The layout of ``src/`` (issue 14): where the ROS glue lives, checked by scanning imports.

Every Python file of the packages (``src/<distribution>/<package>/**.py``; not the launch
files, setup.py or the launch tests) is parsed with :mod:`ast`, imports inside functions
included, so no rclpy is needed here. The rules:

(a) every import of rclpy, launch or a ROS message package is in a module under a ``ros/``
    directory (the package's ROS adapters);
(b) no node module (``*_node.py``) imports another node module;
(c) every node module imports its helpers from :mod:`mgaxos_kinematics.ros.node_tools`;
(d) a module outside ``ros/`` imports no module of a ``ros`` subpackage (the rclpy-free
    helpers every node shares live outside ``ros/``: ``node_params``, ``dds``). The console-script
    launchers (``_entry.py``) reach their node module by name at run time
    (``importlib.import_module``), which is why they run without ROS; they have no import
    statement of a ``ros`` module to allow.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Top-level names of rclpy, launch and the ROS message packages.
ROS_PACKAGES = frozenset({
    "rclpy", "launch", "launch_ros", "launch_testing", "mgaxos_msgs", "sensor_msgs",
    "std_msgs", "geometry_msgs", "std_srvs", "rcl_interfaces", "builtin_interfaces",
})

#: The one module every node imports its helpers from.
NODE_TOOLS = "mgaxos_kinematics.ros.node_tools"

ROS_INIT = ('"""ROS 2 adapters of this package: the only modules that import rclpy or ROS '
            'message packages."""\n')


def _package_dirs() -> list[Path]:
    """``src/<distribution>/<package>`` for every distribution with a Python package."""
    return sorted(p.parent for p in SRC.glob("*/*/__init__.py"))


def _files() -> dict[str, Path]:
    """``<package>/<sub>/<file>.py`` -> path, for every source file of the packages."""
    out = {}
    for pkg in _package_dirs():
        for path in sorted(pkg.rglob("*.py")):
            out[path.relative_to(pkg.parent).as_posix()] = path
    return out


FILES = _files()


def _module_name(rel: str) -> str:
    parts = rel[:-3].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(rel): rel for rel in FILES}


@functools.cache
def _imports(rel: str) -> tuple[tuple[int, str, str], ...]:
    """(line, module imported, source text) of every import in the file, relative imports
    resolved; ``from X import Y`` gives ``X.Y`` when that is a module of ours, else ``X``
    (once per module: ``from rclpy.qos import A, B`` is one entry)."""
    source = FILES[rel].read_text()
    here = _module_name(rel).split(".")
    package = here if rel.endswith("__init__.py") else here[:-1]
    out = []
    for node in ast.walk(ast.parse(source, filename=rel)):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        text = " ".join(ast.get_source_segment(source, node).split())
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name, text) for a in node.names)
        else:
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            for a in node.names:
                sub = f"{module}.{a.name}"
                out.append((node.lineno, sub if sub in MODULES else module, text))
    return tuple(dict.fromkeys(out))


def _in_ros(rel: str) -> bool:
    return "ros" in rel.split("/")[:-1]


def _is_ros_module(module: str) -> bool:
    return "ros" in module.split(".")[1:]


NODE_FILES = sorted(rel for rel in FILES if rel.endswith("_node.py"))


def test_the_scan_sees_the_packages_and_the_five_nodes():
    assert {p.name for p in _package_dirs()} >= {
        "mgaxos_kinematics", "mgaxos_servo_sim", "mgaxos_trajectory"}
    assert {Path(rel).stem for rel in NODE_FILES} >= {
        "tpik_node", "servo_node", "trajectory_node", "teleop_node", "console_node"}


@pytest.mark.parametrize("rel", sorted(FILES))
def test_ros_imports_only_under_ros(rel):
    """(a) rclpy, launch and ROS message packages are imported only in ``ros/`` modules."""
    if _in_ros(rel):
        return
    bad = [f"{rel}:{line}: {text}" for line, module, text in _imports(rel)
           if module.split(".")[0] in ROS_PACKAGES]
    assert not bad, "ROS import outside a ros/ directory:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", NODE_FILES)
def test_a_node_imports_no_other_node(rel):
    """(b) no node module imports another node's module."""
    bad = [f"{rel}:{line}: {text}" for line, module, text in _imports(rel)
           if module.split(".")[-1].endswith("_node") and module != _module_name(rel)]
    assert not bad, "node module imports another node module:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", NODE_FILES)
def test_every_node_imports_node_tools(rel):
    """(c) the shared node helpers come from one module."""
    assert any(m == NODE_TOOLS for _, m, _ in _imports(rel)), (
        f"{rel} does not import its helpers from {NODE_TOOLS}")


@pytest.mark.parametrize("rel", sorted(r for r in FILES if not _in_ros(r)))
def test_outside_ros_imports_only_the_rclpy_free_ros_modules(rel):
    """(d) code outside ``ros/`` imports no ROS adapter."""
    bad = [f"{rel}:{line}: {text}" for line, module, text in _imports(rel)
           if _is_ros_module(module)]
    assert not bad, "module outside ros/ imports a ROS adapter:\n" + "\n".join(bad)


@pytest.mark.parametrize("pkg", _package_dirs(), ids=lambda p: p.name)
def test_ros_subpackage_init_is_the_agreed_line(pkg):
    init = pkg / "ros" / "__init__.py"
    if init.exists():
        assert init.read_text() == ROS_INIT, f"{init.relative_to(SRC)}: not the agreed one line"


#: Size rules of issue 14: a file a reader can hold, a function that fits on a screen or two.
MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 120


@pytest.mark.parametrize("rel", sorted(FILES))
def test_source_files_stay_readable(rel):
    """No source file over ~700 lines, no function or method over ~120 lines (docstring
    included): beyond that a module is two concepts and a function is several steps."""
    source = FILES[rel].read_text()
    n_lines = source.count("\n")
    assert n_lines <= MAX_FILE_LINES, f"{rel}: {n_lines} lines > {MAX_FILE_LINES}: split it"
    long = [f"{rel}:{node.lineno}: {node.name} is {node.end_lineno - node.lineno + 1} lines"
            for node in ast.walk(ast.parse(source))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(long)
