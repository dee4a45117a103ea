"""The layout of ``src/`` (issues 14, 27): where the ROS glue and the proving ground live,
checked by scanning imports.

Every Python file of the packages (``src/<distribution>/<package>/**.py``; not the launch
files, setup.py or the launch tests) is parsed with :mod:`ast`, imports inside functions
included, so no rclpy is needed here. The rules:

(a) every import of rclpy, launch or a ROS message package is in a module under a ``ros/``
    directory (the package's ROS adapters);
(b) no node module (``*_node.py``) imports another node module;
(c) every node module imports its helpers from :mod:`mgaxos_kinematics.ros.node_tools`;
(d) a module outside ``ros/`` imports no module of a ``ros`` subpackage, of its own package or
    another, with no exceptions: the rclpy-free helpers every node shares live outside
    ``ros/`` (``mgaxos_kinematics.node_params``, ``mgaxos_kinematics.dds``), and a command line
    that drives a rig lives in ``ros/`` with it (``mgaxos_campaigns.ros.node_campaign``). The
    console-script launchers (``_entry.py``) reach their node module by name at run time
    (``importlib.import_module``), which is why they run without ROS; they have no import
    statement of a ``ros`` module;
(e) no product package (every distribution but the proving ground ``mgaxos_campaigns``)
    imports the proving ground: not its modules, not its launch tests or launch files (every
    ``.py`` file of the distribution), and its package.xml names it in no dependency (not even
    a test_depend: mgaxos_campaigns depends on the product packages, and colcon orders
    packages on test dependencies too, so that would be a cycle).

Each rule is a function over a :class:`Tree`; the tests at the end run each one on a small
synthetic tree with a violation, so that a rule that stopped catching one would be seen.
"""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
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

#: The proving ground: campaigns, profile, rigs and harnesses. Nothing of the product imports it.
PROVING_GROUND = "mgaxos_campaigns"
#: The product: what runs the exoskeleton. Every Python distribution is one or the other.
PRODUCT = frozenset({"mgaxos_kinematics", "mgaxos_servo_sim", "mgaxos_trajectory"})

ROS_INIT = ('"""ROS 2 adapters of this package: the only modules that import rclpy or ROS '
            'message packages."""\n')


def _module_name(rel: str) -> str:
    parts = rel[:-3].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _in_ros(rel: str) -> bool:
    return "ros" in rel.split("/")[:-1]


def _is_ros_module(module: str) -> bool:
    return "ros" in module.split(".")[1:]


class Tree:
    """The Python packages under a ``src/`` directory (the repository's, or a test's)."""

    def __init__(self, src: Path) -> None:
        self.src = src
        #: ``src/<distribution>/<package>`` for every distribution with a Python package
        self.package_dirs = sorted(p.parent for p in src.glob("*/*/__init__.py"))
        #: ``<package>/<sub>/<file>.py`` -> path, for every source file of the packages
        self.files = {path.relative_to(pkg.parent).as_posix(): path
                      for pkg in self.package_dirs for path in sorted(pkg.rglob("*.py"))}
        self.modules = {_module_name(rel): rel for rel in self.files}
        self._imports: dict[str, tuple[tuple[int, str, str], ...]] = {}

    def distributions(self) -> list[str]:
        return [p.parent.name for p in self.package_dirs]

    def distribution_files(self, dist: str) -> dict[str, Path]:
        """``<dist>/<path>.py`` -> path for every .py file of a distribution: its package, its
        launch tests and launch files, setup.py (not the console's npm packages)."""
        root = self.src / dist
        return {f"{dist}/{p.relative_to(root).as_posix()}": p for p in sorted(root.rglob("*.py"))
                if "node_modules" not in p.parts}

    def imports(self, rel: str, path: Path | None = None) -> tuple[tuple[int, str, str], ...]:
        """(line, module imported, source text) of every import in the file, relative imports
        resolved; ``from X import Y`` gives ``X.Y`` when that is a module of ours, else ``X``
        (once per module: ``from rclpy.qos import A, B`` is one entry). ``path``: a file that
        is not a package module (a launch test), ``rel`` then only names it."""
        if rel not in self._imports:
            self._imports[rel] = self._scan(rel, path or self.files[rel])
        return self._imports[rel]

    def _scan(self, rel: str, path: Path) -> tuple[tuple[int, str, str], ...]:
        source = path.read_text()
        here = _module_name(rel).split(".")
        package = here if rel.endswith("__init__.py") else here[:-1]
        out = []
        for node in ast.walk(ast.parse(source, filename=rel)):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            text = " ".join(ast.get_source_segment(source, node).split())
            if isinstance(node, ast.Import):
                out.extend((node.lineno, a.name, text) for a in node.names)
                continue
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            for a in node.names:
                sub = f"{module}.{a.name}"
                out.append((node.lineno, sub if sub in self.modules else module, text))
        return tuple(dict.fromkeys(out))


# ============================================================================ the rules
def ros_imports_outside_ros(tree: Tree, rel: str) -> list[str]:
    """(a) imports of rclpy, launch or a message package by a module outside ``ros/``."""
    if _in_ros(rel):
        return []
    return [f"{rel}:{line}: {text}" for line, module, text in tree.imports(rel)
            if module.split(".")[0] in ROS_PACKAGES]


def other_node_imports(tree: Tree, rel: str) -> list[str]:
    """(b) imports of another node module by a node module."""
    return [f"{rel}:{line}: {text}" for line, module, text in tree.imports(rel)
            if module.split(".")[-1].endswith("_node") and module != _module_name(rel)]


def ros_module_imports_outside_ros(tree: Tree, rel: str) -> list[str]:
    """(d) imports of a ``ros`` subpackage's module by a module outside ``ros/``."""
    if _in_ros(rel):
        return []
    return [f"{rel}:{line}: {text}" for line, module, text in tree.imports(rel)
            if _is_ros_module(module)]


def proving_ground_imports(tree: Tree, dist: str) -> list[str]:
    """(e) imports of the proving ground by any .py file of the product distribution ``dist``,
    and dependencies on it in its package.xml."""
    bad = []
    for rel, path in tree.distribution_files(dist).items():
        in_package = rel.removeprefix(f"{dist}/")
        key = in_package if in_package in tree.files else rel
        bad += [f"{rel}:{line}: {text}"
                for line, module, text in tree.imports(key, None if key == in_package else path)
                if module.split(".")[0] == PROVING_GROUND]
    manifest = tree.src / dist / "package.xml"
    if manifest.is_file():
        bad += [f"{dist}/package.xml: <{e.tag}>{PROVING_GROUND}</{e.tag}>"
                for e in ET.parse(manifest).getroot()
                if e.tag.endswith("depend") and (e.text or "").strip() == PROVING_GROUND]
    return bad


# ============================================================================ the repository
TREE = Tree(SRC)
FILES = TREE.files
NODE_FILES = sorted(rel for rel in FILES if rel.endswith("_node.py"))


def test_the_scan_sees_the_packages_and_the_five_nodes():
    assert set(TREE.distributions()) >= PRODUCT | {PROVING_GROUND}
    assert {Path(rel).stem for rel in NODE_FILES} >= {
        "tpik_node", "servo_node", "trajectory_node", "teleop_node", "console_node"}


def test_every_package_is_product_or_the_proving_ground():
    """A new package is classified here, so that rule (e) knows whether it may use the rigs."""
    assert set(TREE.distributions()) == PRODUCT | {PROVING_GROUND}


@pytest.mark.parametrize("rel", sorted(FILES))
def test_ros_imports_only_under_ros(rel):
    """(a) rclpy, launch and ROS message packages are imported only in ``ros/`` modules."""
    bad = ros_imports_outside_ros(TREE, rel)
    assert not bad, "ROS import outside a ros/ directory:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", NODE_FILES)
def test_a_node_imports_no_other_node(rel):
    """(b) no node module imports another node's module."""
    bad = other_node_imports(TREE, rel)
    assert not bad, "node module imports another node module:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", NODE_FILES)
def test_every_node_imports_node_tools(rel):
    """(c) the shared node helpers come from one module."""
    assert any(m == NODE_TOOLS for _, m, _ in TREE.imports(rel)), (
        f"{rel} does not import its helpers from {NODE_TOOLS}")


@pytest.mark.parametrize("rel", sorted(r for r in FILES if not _in_ros(r)))
def test_outside_ros_imports_no_ros_module(rel):
    """(d) code outside ``ros/`` imports no module of a ``ros/`` directory."""
    bad = ros_module_imports_outside_ros(TREE, rel)
    assert not bad, "module outside ros/ imports from a ros/ directory:\n" + "\n".join(bad)


@pytest.mark.parametrize("dist", sorted(PRODUCT))
def test_no_product_package_imports_the_proving_ground(dist):
    """(e) the product never imports, nor depends on, the proving ground."""
    bad = proving_ground_imports(TREE, dist)
    assert not bad, f"{dist} uses the proving ground {PROVING_GROUND}:\n" + "\n".join(bad)


@pytest.mark.parametrize("pkg", TREE.package_dirs, ids=lambda p: p.name)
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


# ============================================================================ the rules catch
def _tree(tmp_path: Path, files: dict[str, str]) -> Tree:
    """A ``src/`` of the given files (``<dist>/<path>``: text), each package directory with an
    ``__init__.py``."""
    src = tmp_path / "src"
    for rel, text in files.items():
        path = src / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        dist, top = rel.split("/")[:2]
        if rel.endswith(".py") and top == dist:  # a module of the package, not a launch test
            for d in path.relative_to(src / dist).parents[:-1]:
                (src / dist / d / "__init__.py").touch()
    return Tree(src)


def test_rule_a_catches_rclpy_and_messages_outside_ros(tmp_path):
    tree = _tree(tmp_path, {
        "pkg/pkg/logic.py": "import rclpy\n",
        "pkg/pkg/sub/lazy.py": "def f():\n    from sensor_msgs.msg import JointState\n",
        "pkg/pkg/ros/adapter.py": "import rclpy\nfrom std_msgs.msg import Float64MultiArray\n",
        "pkg/pkg/plain.py": "import numpy\n",
    })
    assert ros_imports_outside_ros(tree, "pkg/logic.py") == ["pkg/logic.py:1: import rclpy"]
    assert ros_imports_outside_ros(tree, "pkg/sub/lazy.py") == [
        "pkg/sub/lazy.py:2: from sensor_msgs.msg import JointState"]
    assert ros_imports_outside_ros(tree, "pkg/ros/adapter.py") == []
    assert ros_imports_outside_ros(tree, "pkg/plain.py") == []


def test_rule_b_catches_a_node_importing_another(tmp_path):
    tree = _tree(tmp_path, {
        "pkg/pkg/ros/a_node.py": "from . import b_node\n",
        "pkg/pkg/ros/b_node.py": "from .tools import x\n",
        "pkg/pkg/ros/tools.py": "x = 1\n",
    })
    assert other_node_imports(tree, "pkg/ros/a_node.py") == [
        "pkg/ros/a_node.py:1: from . import b_node"]
    assert other_node_imports(tree, "pkg/ros/b_node.py") == []


def test_rule_d_catches_library_code_importing_from_ros(tmp_path):
    tree = _tree(tmp_path, {
        "pkg/pkg/logic.py": "from .ros import adapter\n",
        "pkg/pkg/cli.py": "def main():\n    from pkg.ros.rig import Rig\n",
        "pkg/pkg/sub/deep.py": "from ..ros.rig import Rig\n",
        "pkg/pkg/other.py": "import lib.ros.params\n",
        "pkg/pkg/fine.py": "from .node_params import ParamSpec\nfrom lib.dds import env\n",
        "pkg/pkg/ros/adapter.py": "from . import rig\nfrom ..fine import ParamSpec\n",
        "pkg/pkg/ros/rig.py": "class Rig: ...\n",
        "pkg/pkg/node_params.py": "class ParamSpec: ...\n",
        "lib/lib/ros/params.py": "",
        "lib/lib/dds.py": "",
    })
    assert ros_module_imports_outside_ros(tree, "pkg/logic.py") == [
        "pkg/logic.py:1: from .ros import adapter"]
    assert ros_module_imports_outside_ros(tree, "pkg/cli.py") == [
        "pkg/cli.py:2: from pkg.ros.rig import Rig"]
    assert ros_module_imports_outside_ros(tree, "pkg/sub/deep.py") == [
        "pkg/sub/deep.py:1: from ..ros.rig import Rig"]
    assert ros_module_imports_outside_ros(tree, "pkg/other.py") == [
        "pkg/other.py:1: import lib.ros.params"]
    assert ros_module_imports_outside_ros(tree, "pkg/fine.py") == []
    assert ros_module_imports_outside_ros(tree, "pkg/ros/adapter.py") == []


PACKAGE_XML = """<?xml version="1.0"?>
<package format="3">
  <name>{name}</name>
  <exec_depend>mgaxos_kinematics</exec_depend>
  {extra}
</package>
"""


@pytest.mark.parametrize("extra", ["<exec_depend>mgaxos_campaigns</exec_depend>",
                                   "<test_depend>mgaxos_campaigns</test_depend>",
                                   "<depend>mgaxos_campaigns</depend>"])
def test_rule_e_catches_a_product_depending_on_the_proving_ground(tmp_path, extra):
    tree = _tree(tmp_path, {
        "mgaxos_trajectory/package.xml": PACKAGE_XML.format(name="mgaxos_trajectory",
                                                            extra=extra),
        "mgaxos_trajectory/mgaxos_trajectory/logic.py": "import numpy\n",
    })
    tag = extra.split(">")[0][1:]
    assert proving_ground_imports(tree, "mgaxos_trajectory") == [
        f"mgaxos_trajectory/package.xml: <{tag}>mgaxos_campaigns</{tag}>"]


def test_rule_e_catches_a_product_importing_the_proving_ground(tmp_path):
    tree = _tree(tmp_path, {
        "mgaxos_trajectory/package.xml": PACKAGE_XML.format(name="mgaxos_trajectory", extra=""),
        "mgaxos_trajectory/mgaxos_trajectory/logic.py": "import mgaxos_campaigns.library\n",
        "mgaxos_trajectory/mgaxos_trajectory/ros/a_node.py":
            "def f():\n    from mgaxos_campaigns.ros import campaign_rig\n",
        "mgaxos_trajectory/test/test_launch.py": "from mgaxos_campaigns.node_cases import X\n",
        "mgaxos_trajectory/launch/x.launch.py": "import mgaxos_campaigns\n",
        "mgaxos_trajectory/mgaxos_trajectory/fine.py": "from mgaxos_kinematics import dds\n",
        "mgaxos_campaigns/mgaxos_campaigns/library.py": "from mgaxos_trajectory import fine\n",
    })
    assert proving_ground_imports(tree, "mgaxos_trajectory") == [
        "mgaxos_trajectory/launch/x.launch.py:1: import mgaxos_campaigns",
        "mgaxos_trajectory/mgaxos_trajectory/logic.py:1: import mgaxos_campaigns.library",
        "mgaxos_trajectory/mgaxos_trajectory/ros/a_node.py:2: "
        "from mgaxos_campaigns.ros import campaign_rig",
        "mgaxos_trajectory/test/test_launch.py:1: from mgaxos_campaigns.node_cases import X",
    ]
    # the other way round is the point of the proving ground
    assert proving_ground_imports(tree, "mgaxos_campaigns") == []
