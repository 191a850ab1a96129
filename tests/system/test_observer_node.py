"""The observer as a real process: killed with SIGKILL mid-jump (its bag repaired by
`terrain-jump bag repair`), and stopped with SIGTERM mid-jump (its bag finished whole).

An executor process (the sim rig paced on the wall clock, so a jump lasts long
enough to stop the observer in it) and observer processes, on a domain of this
test; the goals come from this process (ExecuteJumpClient), the plan from the core
planner here.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from suite_support import (  # noqa: E402
    TERRAIN_JUMP,
    ExecutorProcess,
    ObserverProcess,
    bare_env,
    spare_domain,
)

# timing (real-time jumps on the sim rig): run alone (tools/run_pytest.sh).
pytestmark = pytest.mark.timing
WAIT_S = 120.0


def own_domain() -> int:
    """A domain of this module's own (other modules' suites may run on the run's domain)."""
    return spare_domain(2)


def jump_in_thread(client: Any, goal: Any) -> tuple[threading.Thread, dict[str, Any]]:
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["out"] = client.execute(goal, WAIT_S)
        except BaseException as exc:  # reported by the caller's assertion
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, box


def bags_in(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.is_dir()) if directory.is_dir() else []


def test_the_observer_stopped_mid_jump_leaves_a_readable_bag(tmp_path: Path) -> None:
    from terrain_jump.bags.reader import bag_info, read_messages
    from terrain_jump.params import load_model_params
    from terrain_jump.planning.planner import plan_jump
    from terrain_jump.ros import conversions
    from terrain_jump.ros.clients import ExecuteJumpClient

    plan = plan_jump(load_model_params("poppy_seeds"), 0.06, time_limit_s=30.0).plan
    assert plan is not None
    env = {"ROS_DOMAIN_ID": str(own_domain())}
    executor = ExecutorProcess(tmp_path, {"sim": {"camera_pretrigger_s": 0.1}}, env=env)
    observers: list[ObserverProcess] = []
    try:
        executor.wait_ready(WAIT_S)
        with ExecuteJumpClient(node_name="observer_kill_test",
                               domain=own_domain()) as client:
            client.wait_for_server(WAIT_S)
            for sig, name in ((signal.SIGKILL, "killed"), (signal.SIGTERM, "terminated")):
                observer = ObserverProcess(tmp_path, {"bag_dir": str(tmp_path / name)},
                                           env=env, name=name)
                observers.append(observer)
                observer.wait_ready(WAIT_S)
                time.sleep(3.0)  # the observer's subscriptions match the executor's
                thread, box = jump_in_thread(client, client.goal(conversions.plan_to_msg(plan)))
                observer.wait_for("recording", WAIT_S)
                time.sleep(0.5)  # mid-jump, a few chunks flushed
                observer.proc.send_signal(sig)
                observer.proc.wait(timeout=30)
                thread.join(timeout=WAIT_S)
                # The executor was not affected.
                assert "out" in box and box["out"].success, box
        killed, = bags_in(tmp_path / "killed")
        terminated, = bags_in(tmp_path / "terminated")
        # SIGTERM: the bag is whole (metadata.yaml, MCAP footer) and says which jump.
        assert observers[1].proc.returncode == 0, observers[1].output()
        info = bag_info(terminated)
        assert info.custom_data["plan_id"] == plan.id
        assert {t.name for t in info.topics if t.message_count} >= {"/rod_track",
                                                                     "/actuator_state"}
        # SIGKILL: no metadata; `bag info` says to repair, `bag repair` recovers the chunks.
        assert not (killed / "metadata.yaml").exists()
        before = subprocess.run([str(TERRAIN_JUMP), "bag", "info", str(killed)],
                                capture_output=True, text=True, env=bare_env(), timeout=60)
        assert before.returncode == 2 and "bag repair" in before.stderr
        repair = subprocess.run([str(TERRAIN_JUMP), "bag", "repair", str(killed), "--json"],
                                capture_output=True, text=True, env=bare_env(), timeout=60)
        assert repair.returncode == 0, repair.stderr
        fixed = json.loads(repair.stdout)
        assert fixed["repaired"] and fixed["counts"].get("/rod_track", 0) >= 1, fixed
        track = [m.message for m in read_messages(killed, ["/rod_track"])]
        assert track and all(m.plan_id == plan.id for m in track)
    finally:
        for observer in observers:
            observer.close()
        executor.close()


def test_the_image_path_rendered_frames_tracked_and_recorded(tmp_path: Path) -> None:
    """The executor renders a 512 x 64 frame per camera sample; the observer (its own
    process, as in the suite) tracks them (track_frames) and finds the apex from the
    frames alone; the frames are in the jump's bag."""
    from terrain_jump import topics
    from terrain_jump.bags.reader import bag_info, read_messages
    from terrain_jump.params import load_model_params
    from terrain_jump.planning.planner import plan_jump
    from terrain_jump.ros import conversions
    from terrain_jump.ros.clients import ExecuteJumpClient

    plan = plan_jump(load_model_params("poppy_seeds"), 0.06, time_limit_s=30.0).plan
    assert plan is not None
    domain = spare_domain(3)  # not the other test's (its processes may linger)
    env = {"ROS_DOMAIN_ID": str(domain)}
    executor = ExecutorProcess(tmp_path, {"camera_frames": True,
                                          "sim": {"camera_pretrigger_s": 0.1}}, env=env)
    observer = ObserverProcess(tmp_path, {"track_frames": True, "metres_per_pixel": 2e-4,
                                          "zero_height_row": 360.0}, env=env)
    try:
        executor.wait_ready(WAIT_S)
        observer.wait_ready(WAIT_S)
        with ExecuteJumpClient(node_name="frames_test_client", domain=domain) as client:
            client.wait_for_server(WAIT_S)
            time.sleep(3.0)  # the observer's subscriptions match the executor's
            out = client.execute(client.goal(conversions.plan_to_msg(plan)), WAIT_S)
        assert out.success, out.result.message
        deadline = time.monotonic() + 30.0
        while not bags_in(tmp_path / "bags") and time.monotonic() < deadline:
            time.sleep(0.1)
        observer.wait_for("apex", 30.0)
        bag = bags_in(tmp_path / "bags")[0]
        deadline = time.monotonic() + 30.0
        while not (bag / "metadata.yaml").is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        # One jump, one bag: batches trailing its end, however late, open no other.
        time.sleep(2.0)
        assert bags_in(tmp_path / "bags") == [bag]
        info = bag_info(bag)
        counts = {t.name: t.message_count for t in info.topics}
        # A frame per camera sample is published; some may be lost to the keep-last
        # queue on a loaded machine, which the apex fit rides out.
        samples = sum(len(m.message.time) for m in read_messages(bag, [topics.ROD_TRACK_TOPIC]))
        # (39 % arrived in one clean-clone run: DDS drops frames on the keep-last queue.)
        assert counts[topics.CAMERA_IMAGE_TOPIC] >= 0.25 * samples, (counts, samples)
        apex = info.jump["observed_apex_height_m"]
        assert abs(apex - plan.predicted_apex_height_m) < 0.003, apex
    finally:
        observer.close()
        executor.close()
