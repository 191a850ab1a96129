"""Process supervision for ``terrain-jump launch`` (ROS-free).

Starts each node of a profile as its own process (its own session, so a
Ctrl-C in the terminal reaches only the launcher), logs each to
``<run dir>/<node>.log``, and then watches them:

- on Ctrl-C / SIGTERM / SIGHUP it stops every node: SIGINT (rclpy's clean
  shutdown), then SIGTERM and finally SIGKILL for a node that does not exit
  within its time-out; a second Ctrl-C skips to the next step;
- when a node exits by itself it says which one and why (exit code or
  signal, and the last lines of its log), stops the others the same way, and
  the launcher exits non-zero.

Nodes also die with the launcher if it is killed (PR_SET_PDEATHSIG).
Everything is checked before anything starts: a missing executable, params
file or a bad override file starts nothing.
"""

from __future__ import annotations

import ctypes
import datetime as _dt
import fnmatch
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml

from terrain_jump.errors import TerrainJumpError
from terrain_jump.parameter_spec import ParameterSpec
from terrain_jump.suite.profiles import NodeSpec, Profile

#: How long nodes get to exit after SIGINT, then after SIGTERM [s].
SIGINT_TIMEOUT_S = 10.0
SIGTERM_TIMEOUT_S = 5.0
SIGKILL_TIMEOUT_S = 5.0
POLL_INTERVAL_S = 0.05
#: How long a node with a ready_file gets to write it before the launch fails [s].
READY_TIMEOUT_S = 60.0
LOG_TAIL_LINES = 20

_PR_SET_PDEATHSIG = 1


class LaunchError(TerrainJumpError, RuntimeError):
    """Launch refused before anything started; the message says why."""


@dataclass
class ResolvedNode:
    """A node ready to start: its spec, command line and log file."""

    spec: NodeSpec
    command: list[str]
    params_files: list[Path]

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class _Running:
    node: ResolvedNode
    process: subprocess.Popen[bytes]
    log_path: Path
    stop_signal: int | None = None  # last signal the launcher sent
    returncode: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)


# --- resolving ---------------------------------------------------------------


def ament_prefixes(env: Mapping[str, str]) -> list[Path]:
    """The install prefixes of AMENT_PREFIX_PATH, in order."""
    return [Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_executable(package: str, executable: str, env: Mapping[str, str]) -> Path:
    """``<prefix>/lib/<package>/<executable>`` of the first prefix that has the
    package in its ament index (what ``ros2 run`` does)."""
    prefixes = ament_prefixes(env)
    for prefix in prefixes:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            exe = prefix / "lib" / package / executable
            if exe.is_file() and os.access(exe, os.X_OK):
                return exe
            raise LaunchError(
                f"package {package!r} (in {prefix}) has no executable {executable!r}: "
                f"expected {exe}; rebuild the workspace (make setup)"
            )
    searched = ", ".join(str(p) for p in prefixes) or "AMENT_PREFIX_PATH is empty"
    raise LaunchError(
        f"package {package!r} is not in the ROS workspace (searched: {searched}); "
        f"build it with `make setup`"
    )


def _section_matches(section: str, node_name: str) -> bool:
    """Whether a params-file section name applies to a node (ROS rules, no namespaces)."""
    s = section.strip()
    if s in ("/**", "**"):
        return True
    s = s.lstrip("/")
    if "*" in s:
        return fnmatch.fnmatchcase(node_name, s.replace("**", "*"))
    return s == node_name


def check_params_file(
    path: Path,
    node_names: Sequence[str],
    tables: Mapping[str, Sequence[ParameterSpec]] | None = None,
) -> None:
    """Refuse a ROS params file that is missing, not UTF-8 YAML, not in the
    ``node: ros__parameters: {...}`` shape, or names a node the profile lacks.

    ``tables`` (node name -> its parameter table, :mod:`terrain_jump.parameter_spec`)
    also checks every value as the node would (rclpy's types and the declared ranges)
    and refuses a key the node does not declare: a value the node refuses must not
    pass here, or the launcher would start a node that dies at once (or, for an
    override rclpy drops, one that runs with its default).
    """
    where = str(path)
    if not path.is_file():
        raise LaunchError(f"params file {where} does not exist")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise LaunchError(f"params file {where}: cannot read it: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise LaunchError(
            f"params file {where}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
            f"offset {exc.start}); save it as UTF-8"
        ) from None
    except yaml.YAMLError as exc:
        raise LaunchError(f"params file {where}: not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise LaunchError(
            f"params file {where}: expected a ROS parameter file, a mapping of node "
            f"names to {{ros__parameters: {{...}}}}, e.g. 'planner_node: {{ros__parameters: "
            f"{{default_terrain: rigid}}}}'"
        )
    for section, body in data.items():
        section = str(section)
        if not isinstance(body, dict) or set(body) != {"ros__parameters"}:
            raise LaunchError(
                f"params file {where}: section {section!r} must hold exactly one key, "
                f"'ros__parameters', with the node's parameters under it"
            )
        if not isinstance(body["ros__parameters"], dict):
            raise LaunchError(
                f"params file {where}: {section}.ros__parameters must be a mapping of "
                f"parameter names to values"
            )
        if not any(_section_matches(section, n) for n in node_names):
            raise LaunchError(
                f"params file {where}: section {section!r} matches no node of this "
                f"profile (nodes: {', '.join(node_names)}; '/**' means all)"
            )
        for name in node_names:
            table = (tables or {}).get(name)
            if table is not None and _section_matches(section, name):
                _check_values(where, section, name, body["ros__parameters"], table)


#: Parameters rclpy declares on every node itself (both booleans).
ROS_BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def _check_values(where: str, section: str, node: str, values: Mapping[Any, Any],
                  table: Sequence[ParameterSpec]) -> None:
    """Check one section's values against a node's parameter table (see above)."""
    specs = {spec.name: spec for spec in table}
    for key, value in _flattened(values).items():
        if str(key) in ROS_BUILTIN_PARAMETERS:
            if not isinstance(value, bool):
                raise LaunchError(
                    f"params file {where}: {section}.ros__parameters.{key}: must be of "
                    f"type bool, got {value!r}"
                )
            continue
        spec = specs.get(str(key))
        if spec is None:
            raise LaunchError(
                f"params file {where}: {section}.ros__parameters: unknown parameter "
                f"{key!r} for node {node!r}; it knows: {', '.join(specs)}"
            )
        reason = spec.check_value(value)
        if reason:
            raise LaunchError(
                f"params file {where}: {section}.ros__parameters.{key}: {reason}"
            )


def _flattened(values: Mapping[Any, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings as ROS reads them: ``{sim: {seed: 1}}`` is the parameter
    ``sim.seed`` (a hardware plugin's parameters sit under its name)."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(_flattened(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def resolve_nodes(
    profile: Profile,
    *,
    env: Mapping[str, str],
    params_dir: Path,
    params_override: Path | None = None,
    parameter_tables: Mapping[str, Sequence[ParameterSpec]] | None = None,
) -> list[ResolvedNode]:
    """Commands for every node of a profile; LaunchError before anything starts.

    ``parameter_tables`` (executable -> its parameter table, e.g.
    :data:`terrain_jump.ros.parameters.NODE_PARAMETERS`) checks every value of the
    params files as the node will (see :func:`check_params_file`).
    """
    names = [n.name for n in profile.nodes]
    known = parameter_tables or {}
    tables = {n.name: known[n.executable] for n in profile.nodes if n.executable in known}
    if profile.required_parameters and params_override is None:
        needed = ", ".join(f"{node}.{key}" for node, key in profile.required_parameters)
        raise LaunchError(
            f"profile {profile.name!r} needs --params FILE setting {needed} (e.g. "
            f"{params_dir / 'lab' / 'copley_serial.yaml'}; see params/lab/)"
        )
    if params_override is not None:
        check_params_file(params_override, names, tables)
        check_required_parameters(params_override, profile.required_parameters)
    for extra in dict.fromkeys(f for n in profile.nodes for f in n.extra_params):
        check_params_file(params_dir / extra, names, tables)
    resolved = []
    for spec in profile.nodes:
        exe = find_executable(spec.package, spec.executable, env)
        own = params_dir / spec.params_file
        check_params_file(own, [spec.name], tables)
        files = [own] + [params_dir / f for f in spec.extra_params]
        files += [params_override] if params_override is not None else []
        resolved.append(ResolvedNode(spec, node_command(exe, files, spec.name), files))
    return resolved


def check_required_parameters(path: Path, required: Sequence[tuple[str, str]]) -> None:
    """Refuse a params file (already checked by :func:`check_params_file`) that does not
    set each (node, parameter) of ``required`` in a section naming that node."""
    if not required:
        return
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    for node, key in required:
        values = [_flattened(body["ros__parameters"]) for section, body in data.items()
                  if str(section).strip().lstrip("/") == node]
        if not any(key in v for v in values):
            raise LaunchError(
                f"params file {path}: sets no {node}.ros__parameters.{key}; this profile "
                f"takes it from the file (e.g. '{node}: {{ros__parameters: {{{key}: copley}}}}')"
            )


def node_command(executable: Path, params_files: Sequence[Path], name: str) -> list[str]:
    """The command line of one node (later params files override earlier ones)."""
    cmd = [str(executable), "--ros-args"]
    for f in params_files:
        cmd += ["--params-file", str(f)]
    return cmd + ["-r", f"__node:={name}"]


def make_run_dir(log_root: Path, profile_name: str) -> Path:
    """A new ``<log_root>/<YYYYmmdd-HHMMSS>-<profile>`` directory (and ``latest`` link)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    log_root.mkdir(parents=True, exist_ok=True)
    for n in range(1000):
        run_dir = log_root / (f"{stamp}-{profile_name}" + (f"-{n}" if n else ""))
        try:
            run_dir.mkdir()
            break
        except FileExistsError:
            continue
    else:  # pragma: no cover
        raise LaunchError(f"cannot make a run directory under {log_root}")
    latest = log_root / "latest"
    try:
        if latest.is_symlink() or not latest.exists():
            latest.unlink(missing_ok=True)
            latest.symlink_to(run_dir.name)
    except OSError:
        pass
    return run_dir


def node_environment(base: Mapping[str, str], run_dir: Path) -> dict[str, str]:
    """The nodes' environment: ``base`` plus unbuffered, uncoloured logs in the
    run directory, and DDS discovery kept on this machine unless told otherwise."""
    env = dict(base)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env["ROS_LOG_DIR"] = str(run_dir / "ros")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


# --- running -----------------------------------------------------------------


def describe_exit(returncode: int) -> str:
    """'exited with code 1' / 'killed by signal SIGKILL (9)'."""
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = "signal"
        return f"killed by signal {name} ({-returncode})"
    return f"exited with code {returncode}"


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> list[str]:
    """The last lines of a log file (empty if there is none)."""
    try:
        with path.open("rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 64 * 1024))
            data = fh.read()
    except OSError:
        return []
    return data.decode("utf-8", errors="replace").splitlines()[-lines:]


def _pdeathsig_preexec() -> Callable[[], None] | None:
    """A preexec_fn making the child get SIGTERM when the launcher dies (Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return None

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)

    return preexec


class Launcher:
    """Run a set of nodes until a signal or until one of them exits.

    ``run()`` returns the exit code: 0 when stopped on request and every node
    exited cleanly after SIGINT, 1 when a node died or had to be terminated.
    """

    def __init__(
        self,
        nodes: Sequence[ResolvedNode],
        *,
        env: Mapping[str, str],
        run_dir: Path,
        out: IO[str] | None = None,
        sigint_timeout_s: float = SIGINT_TIMEOUT_S,
        sigterm_timeout_s: float = SIGTERM_TIMEOUT_S,
        ready_timeout_s: float = READY_TIMEOUT_S,
    ) -> None:
        self.nodes = list(nodes)
        self.ready_timeout_s = ready_timeout_s
        self.env = dict(env)
        self.run_dir = run_dir
        self.out = out if out is not None else sys.stdout
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self._signals: list[int] = []
        self._running: list[_Running] = []
        self._not_ready = ""  # a node that never wrote its ready file

    # -- output --------------------------------------------------------------
    def _say(self, text: str) -> None:
        try:
            print(text, file=self.out, flush=True)
        except (OSError, ValueError):  # terminal gone (SIGHUP) or pipe closed:
            pass  # keep supervising; the run directory still has every log

    # -- signals -------------------------------------------------------------
    def _on_signal(self, signum: int, _frame: Any) -> None:
        self._signals.append(signum)

    def _install_handlers(self) -> dict[int, Any]:
        previous: dict[int, Any] = {}
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, self._on_signal)
        return previous

    # -- processes -----------------------------------------------------------
    def _start(self, node: ResolvedNode) -> _Running:
        log_path = self.run_dir / f"{node.name}.log"
        with log_path.open("ab") as log:
            log.write(f"$ {shlex.join(node.command)}\n".encode())
            log.flush()
            process = subprocess.Popen(
                node.command,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=self.env,
                cwd=self.run_dir,
                start_new_session=True,
                preexec_fn=_pdeathsig_preexec(),
            )
        return _Running(node, process, log_path)

    def _poll(self, r: _Running) -> int | None:
        if r.returncode is None:
            r.returncode = r.process.poll()
        return r.returncode

    def _send(self, r: _Running, sig: int) -> None:
        r.stop_signal = sig
        try:
            os.killpg(r.process.pid, sig)  # the node and anything it started
        except ProcessLookupError:
            pass
        except PermissionError:  # pragma: no cover
            r.process.send_signal(sig)

    def _wait_all(self, running: list[_Running], timeout_s: float) -> bool:
        """Wait until all exit; False on time-out or when a new signal arrives."""
        seen = len(self._signals)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(self._poll(r) is not None for r in running):
                return True
            if len(self._signals) > seen:
                return False
            time.sleep(POLL_INTERVAL_S)
        return all(self._poll(r) is not None for r in running)

    def _stop_all(self) -> bool:
        """SIGINT, then SIGTERM, then SIGKILL. True if SIGINT was enough."""
        clean = True
        steps = (
            (signal.SIGINT, self.sigint_timeout_s),
            (signal.SIGTERM, self.sigterm_timeout_s),
            (signal.SIGKILL, SIGKILL_TIMEOUT_S),
        )
        for sig, timeout in steps:
            alive = [r for r in self._running if self._poll(r) is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                clean = False
                names = ", ".join(r.node.name for r in alive)
                self._say(f"still running: {names}; sending {sig.name}")
            for r in alive:
                self._send(r, sig)
            self._wait_all(alive, timeout)
        for r in self._running:  # reap
            if self._poll(r) is None:
                try:
                    r.returncode = r.process.wait(timeout=1.0)
                except subprocess.TimeoutExpired:  # pragma: no cover
                    self._say(f"{r.node.name}: could not be stopped (pid {r.process.pid})")
                    clean = False
        return clean

    def _wait_ready(self, r: _Running) -> bool:
        """Wait for the node's ready file; False when it died, a signal came or it timed out
        (then the node is stopped with the others: a timed-out one counts as dead)."""
        ready = self.run_dir / r.node.spec.ready_file
        deadline = time.monotonic() + self.ready_timeout_s
        while not ready.exists():
            if self._signals or self._poll(r) is not None:
                return False
            if time.monotonic() > deadline:
                self._say(f"node {r.node.name} wrote no {ready} within "
                          f"{self.ready_timeout_s:g} s: "
                          f"the nodes after it would not find it; stopping")
                self._not_ready = r.node.name
                self._signals.append(signal.SIGTERM)
                return False
            time.sleep(POLL_INTERVAL_S)
        self._say(f"{r.node.name} is ready ({ready.name})")
        return True

    def _report_death(self, r: _Running) -> None:
        rc = r.returncode if r.returncode is not None else 0
        self._say(f"node {r.node.name} died: {describe_exit(rc)} (pid {r.process.pid})")
        tail = log_tail(r.log_path)
        if tail:
            self._say(f"last lines of {r.log_path}:")
            for line in tail:
                self._say(f"  | {line}")
        else:
            self._say(f"its log {r.log_path} is empty")

    def run(self) -> int:
        """Start the nodes, supervise them, stop them; return the exit code."""
        previous = self._install_handlers()
        try:
            return self._run()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _run(self) -> int:
        (self.run_dir / "commands.txt").write_text(
            "".join(f"{n.name}: {shlex.join(n.command)}\n" for n in self.nodes), encoding="utf-8"
        )
        for node in self.nodes:
            if self._signals:
                break
            try:
                r = self._start(node)
            except OSError as exc:
                self._say(f"node {node.name}: cannot start {node.command[0]}: {exc}")
                self._stop_all()
                return 1
            self._running.append(r)
            self._say(f"started {node.name} (pid {r.process.pid}), log: {r.log_path}")
            if node.spec.ready_file and not self._wait_ready(r):
                break
        if not self._signals:
            count = len(self._running)
            self._say(
                f"{count} node{'s' if count != 1 else ''} running; Ctrl-C stops "
                f"{'them all' if count != 1 else 'it'}."
            )

        dead: list[_Running] = []
        while not self._signals:
            dead = [r for r in self._running if self._poll(r) is not None]
            if dead:
                break
            time.sleep(POLL_INTERVAL_S)

        if dead:
            for r in dead:
                self._report_death(r)
            others = [r.node.name for r in self._running if r not in dead]
            if others:
                self._say(f"stopping the other nodes: {', '.join(others)}")
        else:
            name = signal.Signals(self._signals[0]).name
            self._say(f"{name} received: stopping all nodes")
        clean = self._stop_all()
        for r in self._running:
            if r in dead:
                continue
            rc = r.returncode if r.returncode is not None else 0
            sent = signal.Signals(r.stop_signal).name if r.stop_signal else "nothing"
            verdict = "stopped" if rc == 0 else f"stopped uncleanly, {describe_exit(rc)}"
            if rc != 0 or r.stop_signal != signal.SIGINT:
                self._say(f"  {r.node.name}: {verdict} (after {sent}); log: {r.log_path}")
            else:
                self._say(f"  {r.node.name}: stopped")
            if rc != 0:
                clean = False
        if dead:
            names = ", ".join(r.node.name for r in dead)
            self._say(f"launch failed: {names} died; logs in {self.run_dir}")
            return 1
        if self._not_ready:
            self._say(f"launch failed: {self._not_ready} never got ready; logs in "
                      f"{self.run_dir}")
            return 1
        if not clean:
            self._say(f"all nodes stopped, not all cleanly; logs in {self.run_dir}")
            return 1
        self._say(f"all nodes stopped; logs in {self.run_dir}")
        return 0
