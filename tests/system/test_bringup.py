"""terrain_bringup and ros2_ws: the suite launch file, the installed parameter
files, finding them with no source checkout, and the workspace's src/ links.

``launch`` / ``launch_ros`` do not install here (not on PyPI), so the launch
files are checked statically (parsed with ast). What colcon installs is
checked in the workspace ``make setup`` built (``--symlink-install``) and in
plain ``colcon build`` runs of terrain_bringup in a temporary workspace.
"""

from __future__ import annotations

import ast
import os
import py_compile
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from suite_support import TEST_DISCOVERY_WAIT_S
from terrain_jump import params, resources
from terrain_jump.errors import ResourceError
from terrain_jump.suite import launcher, workspace
from terrain_jump.suite.profiles import PROFILES, get_profile

REPO = Path(__file__).resolve().parents[2]
BRINGUP = REPO / "terrain_bringup"
LAUNCH_FILE = BRINGUP / "launch" / "suite.launch.py"
OLD_LAUNCH_FILE = REPO / "planner_node" / "launch" / "suite.launch.py"
WS_PACKAGES = ("terrain_msgs", "planner_node", "executor_node", "observer_node", "terrain_bringup")
VENV_BIN = Path(sys.executable).parent
# A hang guard for a child process, not a speed requirement.
PROCESS_TIMEOUT_S = 120.0


def repo_params_files() -> list[str]:
    """Every parameter file of the repository, relative to params/."""
    return sorted(str(p.relative_to(REPO / "params")) for p in (REPO / "params").rglob("*.yaml"))


def built_workspace() -> workspace.Workspace:
    try:
        return workspace.find_workspace()
    except workspace.WorkspaceNotBuiltError as exc:
        pytest.skip(f"ROS workspace not built: {exc}")


def colcon_env() -> dict[str, str]:
    """What tools/setup_env.sh gives colcon: the venv's ROS prefix, nothing sourced."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "PYTHONPATH")}
    venv = str(VENV_BIN.parent)
    env.update(VIRTUAL_ENV=venv, AMENT_PREFIX_PATH=venv, CMAKE_PREFIX_PATH=venv)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env.pop("COLCON_PREFIX_PATH", None)
    return env


def colcon(ws: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(VENV_BIN / "colcon"), *args],
        cwd=ws,
        env=colcon_env(),
        capture_output=True,
        text=True,
        timeout=PROCESS_TIMEOUT_S,
    )


def build_bringup(
    ws: Path, *extra: str, source: Path = BRINGUP
) -> subprocess.CompletedProcess[str]:
    """colcon build of terrain_bringup alone, in a workspace of its own at ``ws``."""
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "terrain_bringup").symlink_to(source)
    return colcon(ws, "build", "--event-handlers", "console_direct+", "status-", *extra)


# --- the launch file (static) ------------------------------------------------------


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    """Calls of ``name(...)`` or ``x.name(...)``."""
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and (
            (isinstance(n.func, ast.Name) and n.func.id == name)
            or (isinstance(n.func, ast.Attribute) and n.func.attr == name)
        )
    ]


def _keywords(call: ast.Call) -> dict[str, ast.expr]:
    return {k.arg: k.value for k in call.keywords if k.arg is not None}


def test_launch_files_compile(tmp_path: Path) -> None:
    for path in (LAUNCH_FILE, OLD_LAUNCH_FILE):
        py_compile.compile(str(path), cfile=str(tmp_path / "x.pyc"), doraise=True)


def test_launch_file_imports_the_profiles_and_hard_codes_no_node() -> None:
    tree = _tree(LAUNCH_FILE)
    imported = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and n.module:
            imported.update(f"{n.module}.{a.name}" for a in n.names)
        elif isinstance(n, ast.Import):
            imported.update(a.name for a in n.names)
    assert "terrain_jump.suite.profiles" in imported
    assert "terrain_jump.suite.launcher" in imported  # check_params_file, as the launcher does

    node_words = {
        word
        for profile in PROFILES.values()
        for spec in profile.nodes
        for word in (spec.name, spec.package, spec.executable, spec.params_file)
    }
    assert node_words, "the profiles name no node at all"
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert not node_words & strings, f"hard-coded node names: {sorted(node_words & strings)}"
    assert not {p for p in PROFILES if p in strings}, "profile names come from the profiles"


def test_launch_file_starts_each_profile_node_with_its_params_and_the_overrides() -> None:
    tree = _tree(LAUNCH_FILE)
    # the profile comes from get_profile (which refuses 'lab' with the launcher's message)
    [get] = _calls(tree, "get_profile")
    assert isinstance(get.func, ast.Attribute) and ast.unparse(get.func.value) == "profiles"
    assert "LaunchConfiguration('profile')" in ast.unparse(get.args[0])
    [check] = _calls(tree, "check_params_file")
    assert isinstance(check.func, ast.Attribute) and ast.unparse(check.func.value) == "launcher"

    args = {
        ast.literal_eval(c.args[0]): _keywords(c) for c in _calls(tree, "DeclareLaunchArgument")
    }
    assert set(args) == {"profile", "params_file"}
    assert ast.unparse(args["profile"]["default_value"]) == "profiles.DEFAULT_PROFILE"
    assert ast.unparse(args["profile"]["choices"]) == "list(profiles.PROFILES)"
    assert ast.literal_eval(args["params_file"]["default_value"]) == ""

    [node] = _calls(tree, "Node")
    kw = _keywords(node)
    for key, field in [("package", "package"), ("executable", "executable"), ("name", "name")]:
        assert ast.unparse(kw[key]) == f"spec.{field}"
    loops = [n for n in ast.walk(tree) if isinstance(n, ast.For) and node in ast.walk(n)]
    assert [ast.unparse(loop.iter) for loop in loops] == ["profile.nodes"]
    # stop everything when one node exits
    [on_exit] = [ast.unparse(kw["on_exit"])]
    assert on_exit.startswith("[Shutdown(")
    # colour codes only for a terminal: emulate_tty is not a constant
    assert not isinstance(kw["emulate_tty"], ast.Constant)
    assert ".isatty()" in ast.unparse(tree)
    # each node's own params file from terrain_bringup's installed share, then the overrides
    assert "get_package_share_directory(PACKAGE)" in ast.unparse(tree)
    assert (
        ast.literal_eval(
            next(
                n.value
                for n in tree.body
                if isinstance(n, ast.Assign) and ast.unparse(n.targets[0]) == "PACKAGE"
            )
        )
        == resources.BRINGUP_PACKAGE
    )


def test_planner_node_launch_file_includes_the_bringup_one() -> None:
    tree = _tree(OLD_LAUNCH_FILE)
    [include] = _calls(tree, "IncludeLaunchDescription")
    assert "PythonLaunchDescriptionSource(suite)" in ast.unparse(include)
    [share] = _calls(tree, "get_package_share_directory")
    assert ast.literal_eval(share.args[0]) == "terrain_bringup"
    join = ast.unparse(next(c for c in _calls(tree, "join") if share in ast.walk(c)))
    assert "'launch', 'suite.launch.py'" in join
    assert not _calls(tree, "Node"), "the node list lives in terrain_bringup only"


def test_bringup_package_manifest_depends_on_every_profile_package() -> None:
    root = ET.parse(BRINGUP / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "terrain_bringup"
    assert root.findtext("export/build_type") == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    packages = {spec.package for profile in PROFILES.values() for spec in profile.nodes}
    assert packages <= deps, f"not exec_depend of terrain_bringup: {sorted(packages - deps)}"
    assert {"launch", "launch_ros", "ament_index_python"} <= deps
    assert (BRINGUP / "resource" / "terrain_bringup").is_file()
    assert (BRINGUP / "setup.cfg").read_text().count("$base/lib/terrain_bringup") == 2


def test_bringup_params_is_a_link_to_the_one_copy() -> None:
    link = BRINGUP / "params"
    assert link.is_symlink() and not os.path.isabs(os.readlink(link))
    assert link.resolve() == (REPO / "params").resolve()


# --- installed files -----------------------------------------------------------------


@pytest.mark.ros
def test_workspace_installs_every_params_file_identical_to_params() -> None:
    ws = built_workspace()
    share = ws.prefix("terrain_bringup") / "share" / "terrain_bringup"
    installed = share / "params"
    names = repo_params_files()
    sim = get_profile("sim")
    # what the task needs at the least: the robot, every terrain, every sim node's file
    assert "robot.yaml" in names
    assert {f"terrains/{t}.yaml" for t in params.terrain_names(REPO / "params")} <= set(names)
    assert {n.params_file for n in sim.nodes} <= set(names)
    for name in names:
        assert (installed / name).is_file(), f"{installed / name} is not installed"
        assert (installed / name).read_bytes() == (REPO / "params" / name).read_bytes()
    # make setup builds with --symlink-install: the files are links to params/
    for name in names:
        assert (installed / name).is_symlink()
        assert (installed / name).resolve() == (REPO / "params" / name).resolve()
    assert (share / "launch" / "suite.launch.py").read_bytes() == LAUNCH_FILE.read_bytes()
    assert (
        ws.prefix("terrain_bringup") / "share/ament_index/resource_index/packages/terrain_bringup"
    ).is_file()
    old = ws.prefix("planner_node") / "share/planner_node/launch/suite.launch.py"
    assert old.read_bytes() == OLD_LAUNCH_FILE.read_bytes()


@pytest.mark.ros
def test_plain_colcon_build_copies_the_params_files(tmp_path: Path) -> None:
    done = build_bringup(tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    installed = tmp_path / "install/terrain_bringup/share/terrain_bringup/params"
    for name in repo_params_files():
        assert not (installed / name).is_symlink(), f"{name} should be a copy"
        assert (installed / name).read_bytes() == (REPO / "params" / name).read_bytes()


@pytest.mark.ros
def test_symlink_install_links_the_params_files(tmp_path: Path) -> None:
    done = build_bringup(tmp_path, "--symlink-install")
    assert done.returncode == 0, done.stdout + done.stderr
    installed = tmp_path / "install/terrain_bringup/share/terrain_bringup/params"
    for name in repo_params_files():
        assert (installed / name).is_symlink(), f"{name} should be a link"
        assert (installed / name).resolve() == (REPO / "params" / name).resolve()


@pytest.mark.ros
def test_a_bringup_copied_without_params_refuses_to_build(tmp_path: Path) -> None:
    copy = tmp_path / "copy" / "terrain_bringup"
    shutil.copytree(BRINGUP, copy, symlinks=True)  # params -> ../params now dangles
    done = build_bringup(tmp_path / "ws", source=copy)
    assert done.returncode != 0
    assert "params/robot.yaml not found" in done.stdout + done.stderr


# --- finding the params with no source checkout -------------------------------------------


@pytest.mark.ros
def test_default_params_dir_is_the_installed_share_without_a_checkout(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    prefix = built_workspace().prefix("terrain_bringup")
    monkeypatch.delenv("TERRAIN_JUMP_PARAMS", raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent{os.pathsep}{prefix}")
    # with a checkout, it wins over the installed files
    assert resources.default_params_dir() == REPO / "params"
    monkeypatch.setattr(resources, "source_checkout", lambda: None)
    found = resources.default_params_dir()
    assert found == prefix / "share" / "terrain_bringup" / "params"
    # the core reads the robot and the terrains from there
    assert params.terrain_names() == params.terrain_names(REPO / "params")
    installed = params.load_model_params("poppy_seeds")
    assert installed == params.load_model_params("poppy_seeds", REPO / "params")


def test_default_params_dir_says_where_it_looked(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.delenv("TERRAIN_JUMP_PARAMS", raising=False)
    monkeypatch.setattr(resources, "source_checkout", lambda: None)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    with pytest.raises(ResourceError) as err:
        resources.default_params_dir()
    text = str(err.value)
    assert "TERRAIN_JUMP_PARAMS is not set" in text
    assert (
        f"not from a source checkout, and no terrain_bringup on AMENT_PREFIX_PATH ({tmp_path})"
        in text
    )
    assert "source install/setup.bash" in text

    # a terrain_bringup installed without its params/
    share = tmp_path / "share" / "terrain_bringup"
    share.mkdir(parents=True)
    (share / "package.xml").write_text("<package/>")
    with pytest.raises(
        ResourceError, match=r"the installed terrain_bringup \(.*\) has no params/robot\.yaml"
    ):
        resources.default_params_dir()

    monkeypatch.delenv("AMENT_PREFIX_PATH")
    with pytest.raises(ResourceError, match=r"no terrain_bringup on AMENT_PREFIX_PATH \(empty\)"):
        resources.default_params_dir()


def test_terrain_jump_params_must_be_a_directory(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("TERRAIN_JUMP_PARAMS", str(tmp_path / "missing"))
    with pytest.raises(ResourceError, match=r"TERRAIN_JUMP_PARAMS=.*missing is not a directory"):
        resources.default_params_dir()
    monkeypatch.setenv("TERRAIN_JUMP_PARAMS", str(tmp_path))
    monkeypatch.setattr(resources, "source_checkout", lambda: None)
    assert resources.default_params_dir() == tmp_path


# --- ros2_ws -------------------------------------------------------------------------------


def test_ros2_ws_src_links_every_package_relatively() -> None:
    src = REPO / "ros2_ws" / "src"
    top_level = sorted(p.parent.name for p in REPO.glob("*/package.xml"))
    assert sorted(WS_PACKAGES) == top_level
    assert sorted(p.name for p in src.iterdir()) == top_level
    for name in WS_PACKAGES:
        link = src / name
        assert link.is_symlink() and not os.path.isabs(os.readlink(link)), link
        assert link.resolve() == (REPO / name).resolve()
        assert (link / "package.xml").is_file()
    assert (REPO / "ros2_ws" / "README.md").is_file()


def test_gitignore_keeps_only_the_build_products_of_ros2_ws_out() -> None:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")

    def ignored(path: str) -> bool:
        done = subprocess.run(
            ["git", "check-ignore", "-q", "--no-index", path], cwd=REPO, check=False
        )
        assert done.returncode in (0, 1), done
        return done.returncode == 0

    for path in ("ros2_ws/build/x", "ros2_ws/install/x", "ros2_ws/log/x"):
        assert ignored(path), path
    for path in ("ros2_ws/README.md", *(f"ros2_ws/src/{p}" for p in WS_PACKAGES)):
        assert not ignored(path), path


@pytest.mark.ros
def test_colcon_finds_the_packages_through_the_src_links() -> None:
    done = colcon(REPO / "ros2_ws", "list")
    assert done.returncode == 0, done.stderr
    found = {}
    for line in done.stdout.splitlines():
        name, path, _kind = line.split("\t")
        found[name] = path
    assert found == {name: f"src/{name}" for name in WS_PACKAGES}


# --- a planner node from an installed workspace, no checkout ------------------------------


@pytest.mark.ros
@pytest.mark.slow
def test_planner_node_plans_from_an_installed_workspace_without_a_checkout(
    tmp_path: Path,
) -> None:
    """The node and the core run from outside the checkout; terrain_bringup is a
    plain (copying) build; the node finds robot.yaml and the terrains there."""
    built_workspace()
    done = build_bringup(tmp_path / "ws")
    assert done.returncode == 0, done.stdout + done.stderr
    prefix = tmp_path / "ws" / "install" / "terrain_bringup"
    installed = prefix / "share" / "terrain_bringup" / "params"
    # the core as a non-editable install would have it: a copy, not in a checkout
    site = tmp_path / "site"
    shutil.copytree(
        REPO / "terrain_jump" / "terrain_jump",
        site / "terrain_jump",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    env = workspace.ros_environment()
    env.pop("TERRAIN_JUMP_PARAMS", None)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")])
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env["AMENT_PREFIX_PATH"]])
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "from terrain_jump import resources as r; "
            "print(r.PACKAGE_DIR); print(r.source_checkout()); print(r.default_params_dir())",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=PROCESS_TIMEOUT_S,
    )
    assert probe.stdout.splitlines() == [str(site / "terrain_jump"), "None", str(installed)], (
        probe.stderr
    )

    overrides = tmp_path / "overrides.yaml"
    overrides.write_text(
        "planner_node:\n  ros__parameters:\n    prefill_cache: false\n"
        f"    cache_dir: {tmp_path / 'cache'}\n    discovery_wait_s: {TEST_DISCOVERY_WAIT_S}\n"
    )
    exe = launcher.find_executable("planner_node", "planner_node", env)
    command = launcher.node_command(
        exe, [installed / "planner_node.yaml", overrides], "planner_node"
    )
    log = tmp_path / "planner_node.log"
    with log.open("w") as out:
        node = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=out, stderr=out)
    try:
        call = subprocess.run(
            [
                str(VENV_BIN / "terrain-jump"),
                "call",
                "plan",
                "--height",
                "0.05",
                "--terrain",
                "rigid",
                "--timeout",
                "60",
            ],
            env={**os.environ},
            capture_output=True,
            text=True,
            timeout=PROCESS_TIMEOUT_S,
        )
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=30)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
    text = log.read_text(errors="replace")
    assert f"parameters from {installed}," in text, text
    assert f"terrains: {', '.join(params.terrain_names(REPO / 'params'))}" in text, text
    assert call.returncode == 0, call.stdout + call.stderr + text
    assert "success: true" in call.stdout
    assert "terrain        rigid" in call.stdout
