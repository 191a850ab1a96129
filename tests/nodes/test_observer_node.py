"""The observer node in this process, over real DDS, following a real sim jump.

An executor node (sim rig, not paced on the wall clock, camera noise 0.5 px,
0.1 s of pre-trigger frames) and an observer node on one isolated Context; the
plan (the core planner's 60 mm on poppy seeds) is latched on /jump_plan as the
planner does and sent as a goal by ExecuteJumpClient. The bag is read back with
rosbags (bags.reader) and, independently, with mcap + mcap-ros2-support.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from terrain_msgs.msg import ApexObservation, JumpPlan  # noqa: E402

from suite_support import IN_PROCESS_WATCHDOG_S, TERRAIN_JUMP, bare_env  # noqa: E402
from terrain_jump import topics  # noqa: E402
from terrain_jump.bags.reader import bag_info, read_messages  # noqa: E402
from terrain_jump.params import load_model_params  # noqa: E402
from terrain_jump.plan import Plan  # noqa: E402
from terrain_jump.planning.planner import plan_jump  # noqa: E402
from terrain_jump.ros import conversions  # noqa: E402
from terrain_jump.ros.clients import ExecuteJumpClient  # noqa: E402
from terrain_jump.ros.executors import SuiteMultiThreadedExecutor  # noqa: E402
from terrain_jump.ros.qos import qos_profile  # noqa: E402

executor_node = pytest.importorskip("executor_node.executor_node")
observer_node = pytest.importorskip("observer_node.observer_node")

#: timing: jumps on the sim rig under the executor's 0.5 s watchdog, streams paced on the
#: wall clock; tools/run_pytest.sh runs these alone.
pytestmark = [pytest.mark.ros, pytest.mark.timing]

WAIT_S = 60.0
#: The rod's apex against the plan's prediction on a matched rig (a fit over 1000 Hz
#: samples of 0.1 mm pixels; the rod is not exactly ballistic at the top).
APEX_TOL_M = 0.003


@pytest.fixture(scope="module")
def plan() -> Plan:
    outcome = plan_jump(load_model_params("poppy_seeds"), 0.06, time_limit_s=30.0)
    assert outcome.plan is not None, outcome.message
    return outcome.plan


class Bench:
    """Executor + observer on one Context, a latched /jump_plan publisher, a client."""

    def __init__(self, ctx: Any, spin: Any, bag_dir: Path) -> None:
        self.executor_node = executor_node.ExecutorNode(
            context=ctx, argv=[], parameter_overrides=[
                # one process for node, rig, observer and client: see IN_PROCESS_WATCHDOG_S
                Parameter("watchdog_timeout_s", value=IN_PROCESS_WATCHDOG_S),
                Parameter("sim.realtime", value=False),
                Parameter("sim.camera_noise_px", value=0.5),
                Parameter("sim.camera_pretrigger_s", value=0.1)])
        self.observer = observer_node.ObserverNode(
            context=ctx, argv=[], parameter_overrides=[
                Parameter("bag_dir", value=str(bag_dir)),
                Parameter("end_linger_s", value=0.3),
                Parameter("idle_timeout_s", value=1.0)])
        self.apexes: list[Any] = []
        self.bags: list[str] = []
        self.observer.create_subscription(ApexObservation, topics.APEX_TOPIC,
                                          self.apexes.append, qos_profile(topics.APEX_QOS))
        self.observer.create_subscription(String, topics.JUMP_BAG_TOPIC,
                                          lambda m: self.bags.append(m.data),
                                          qos_profile(topics.JUMP_BAG_QOS))
        self.plan_pub = self.observer.create_publisher(JumpPlan, topics.JUMP_PLAN_TOPIC,
                                                       qos_profile(topics.JUMP_PLAN_QOS))
        # The observer on a single-threaded executor of its own: on one multi-threaded
        # executor with the executor node in this one process, rclpy's spin loop held the
        # GIL so much that the observer fell seconds behind (batches recorded after their
        # jump had ended, goals timing out: every test of this module failed on a 2-core
        # machine, and passes so).
        self.spinner = SuiteMultiThreadedExecutor(num_threads=4, context=ctx)
        self.spinner.add_node(self.executor_node)
        spin(self.spinner)
        self.observer_spinner = SingleThreadedExecutor(context=ctx)
        self.observer_spinner.add_node(self.observer)
        spin(self.observer_spinner)
        self.client = ExecuteJumpClient(node_name="observer_test_client")
        self.client.wait_for_server(WAIT_S)

    def jump(self, plan: Plan, *, bag_expected: bool = True) -> Any:
        """Execute ``plan``; wait for its bag on /jump_bag (``bag_expected``) or else for
        its apex on /apex."""
        msg = conversions.plan_to_msg(plan)
        self.plan_pub.publish(msg)
        time.sleep(0.3)  # the latched plan reaches the observer before the goal
        # Another plan comes after it (as the demo plans a second terrain): the bag
        # still holds the plan that was executed.
        decoy = conversions.plan_to_msg(plan)
        decoy.id, decoy.terrain = "decoy-plan", "rigid"
        self.plan_pub.publish(decoy)
        time.sleep(0.3)
        # (No bag expected: the client need not wait for one either.)
        out = self.client.execute(self.client.goal(msg), WAIT_S,
                                  observer_wait_s=5.0 if bag_expected else 0.0)
        announced = self.bags if bag_expected else self.apexes
        deadline = time.monotonic() + 20.0
        while not announced and time.monotonic() < deadline:
            time.sleep(0.05)
        return out

    def close(self) -> None:
        self.client.close()
        self.observer.stop()
        self.executor_node.stop()
        self.observer.destroy_node()
        self.executor_node.destroy_node()


@pytest.fixture
def bench(ros_context: Any, spin_in_thread: Any, tmp_path: Path) -> Iterator[Any]:
    made: list[Bench] = []

    def make(bag_dir: Path) -> Bench:
        made.append(Bench(ros_context, spin_in_thread, bag_dir))
        return made[-1]

    yield make
    for b in made:
        b.close()


def test_a_sim_jump_is_recorded_end_to_end_with_its_apex(bench: Any, plan: Plan,
                                                          tmp_path: Path) -> None:
    b = bench(tmp_path / "bags")
    out = b.jump(plan)
    assert out.success, out.result.message
    assert len(b.bags) == 1, "no bag announced on /jump_bag"
    bag = Path(b.bags[0])
    assert bag.parent == tmp_path / "bags" and plan.id.split("_")[0][:8] in bag.name
    # The apex on /apex matches the plan's prediction.
    deadline = time.monotonic() + 5.0
    while not b.apexes and time.monotonic() < deadline:
        time.sleep(0.05)
    assert b.apexes and b.apexes[0].plan_id == plan.id
    assert abs(b.apexes[0].apex_height - plan.predicted_apex_height_m) < APEX_TOL_M
    # Every topic is in the bag, and rosbags decodes every message.
    info = bag_info(bag)
    counts = {t.name: t.message_count for t in info.topics}
    for name in (*topics.RECORDED_TOPICS, *topics.OBSERVER_EXTRA_TOPICS):
        assert counts.get(name, 0) >= 1, (name, counts)
    assert info.jump["plan_id"] == plan.id and info.jump["terrain"] == "poppy_seeds"
    assert counts[topics.JUMP_PLAN_TOPIC] == 1
    assert abs(info.jump["observed_apex_height_m"] - plan.predicted_apex_height_m) < APEX_TOL_M
    assert info.custom_data["parameters_yaml"] == plan.parameters_yaml
    got = list(read_messages(bag))
    result = next(m.message for m in got if m.topic == topics.EXECUTE_JUMP_RESULT_TOPIC)
    assert result.plan_id == plan.id and result.status == "succeeded"
    # The pre-roll: camera samples from before the start of motion are in it.
    track = [m.message for m in got if m.topic == topics.ROD_TRACK_TOPIC]
    assert min(min(m.time) for m in track if len(m.time)) < -0.05
    # mcap's own reader decodes each message from the definitions the bag embeds.
    with open(bag / info.files[0], "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == info.message_count == len(got)
    apex = next(obj for _, channel, _, obj in decoded if channel.topic == topics.APEX_TOPIC)
    assert apex.apex_height == pytest.approx(b.apexes[0].apex_height)

    # `terrain-jump bag play` drives the same observer from the bag: the same apex again,
    # in a second bag.
    del b.apexes[:], b.bags[:]
    played = subprocess.run([str(TERRAIN_JUMP), "bag", "play", str(bag), "--json"],
                            capture_output=True, text=True, env=bare_env(), timeout=120)
    assert played.returncode == 0, played.stderr
    report = json.loads(played.stdout)
    assert report["published"][topics.ROD_TRACK_TOPIC] == counts[topics.ROD_TRACK_TOPIC]
    deadline = time.monotonic() + 20.0
    while not b.bags and time.monotonic() < deadline:
        time.sleep(0.05)
    replayed = [a for a in b.apexes if a.plan_id == plan.id]
    assert replayed, "no apex from the replay"
    assert replayed[0].apex_height == pytest.approx(apex.apex_height, abs=1e-6)
    assert b.bags and Path(b.bags[0]) != bag


@pytest.mark.parametrize("first_try", ["lost", "service not ready"])
def test_a_result_request_that_fails_is_asked_again_and_the_bag_holds_the_result(
        bench: Any, plan: Plan, tmp_path: Path, first_try: str) -> None:
    """The observer's first get_result request never reaches the executor (lost to DDS
    discovery, as a request can be), or the service does not look ready at the goal's
    end (the graph blinks under load): it asks again (observer_node.RESULT_ASK_AGAIN_S),
    and the jump's bag still holds the executor's result."""
    from rclpy.task import Future

    b = bench(tmp_path / "bags")
    client = b.observer._result_client
    real_call, real_ready = client.call_async, client.service_is_ready
    calls: list[Any] = []
    readiness: list[bool] = []

    def call_async(request: Any) -> Any:
        calls.append(request)
        lost = first_try == "lost" and len(calls) == 1
        return Future() if lost else real_call(request)

    def service_is_ready() -> bool:
        readiness.append(first_try != "service not ready" or len(readiness) > 0)
        return readiness[-1] and real_ready()

    client.call_async = call_async
    client.service_is_ready = service_is_ready
    out = b.jump(plan)
    assert out.success, out.result.message
    assert len(b.bags) == 1, "no bag announced on /jump_bag"
    if first_try == "lost":
        assert len(calls) >= 2 and calls[0].goal_id == calls[1].goal_id
    else:
        assert readiness[0] is False and len(readiness) >= 2 and calls
    results = [m.message for m in read_messages(Path(b.bags[0]))
               if m.topic == topics.EXECUTE_JUMP_RESULT_TOPIC]
    assert len(results) == 1 and results[0].plan_id == plan.id
    assert results[0].status == "succeeded"


def test_a_bag_dir_that_cannot_be_written_is_reported_and_observing_goes_on(
        bench: Any, plan: Plan) -> None:
    # /sys refuses new directories even to root (chmod would not stop root).
    b = bench(Path("/sys/terrain_jump_test_bags"))
    out = b.jump(plan, bag_expected=False)
    assert out.success, out.result.message  # the executor is not affected
    deadline = time.monotonic() + 10.0
    while not b.apexes and time.monotonic() < deadline:
        time.sleep(0.05)
    assert b.apexes and b.apexes[0].plan_id == plan.id
    # The observer announces a jump's bag right after its apex (one call,
    # ObserverNode._finish): a bag announced at all would be here well within this.
    time.sleep(2.0)
    assert not b.bags
    recorder = b.observer._recorder
    assert recorder.errors >= 1 and "/sys/terrain_jump_test_bags" in recorder.last_error


def _stream_observer(ros_context: Any, spin_in_thread: Any, tmp_path: Path
                     ) -> tuple[Any, list[Any], list[str]]:
    """An observer following streams alone (idle_timeout_s 0.5, a free apex fit over the
    top half), spun in a thread, with the /apex and /jump_bag it publishes collected."""
    obs = observer_node.ObserverNode(context=ros_context, argv=[], parameter_overrides=[
        Parameter("bag_dir", value=str(tmp_path)), Parameter("idle_timeout_s", value=0.5),
        Parameter("apex_fit_gravity", value=False), Parameter("apex_top_fraction", value=0.5)])
    apexes: list[Any] = []
    bags: list[str] = []
    obs.create_subscription(ApexObservation, topics.APEX_TOPIC, apexes.append,
                            qos_profile(topics.APEX_QOS))
    obs.create_subscription(String, topics.JUMP_BAG_TOPIC, lambda m: bags.append(m.data),
                            qos_profile(topics.JUMP_BAG_QOS))
    spinner = SingleThreadedExecutor(context=ros_context)  # see Bench
    spinner.add_node(obs)
    spin_in_thread(spinner)
    return obs, apexes, bags


def test_a_lab_tracker_stream_alone_makes_a_jump_and_out_of_order_batches_are_skipped(
        ros_context: Any, spin_in_thread: Any, tmp_path: Path) -> None:
    """No executor, no goal status: /rod_track batches of a plan id (a lab tracker) start a
    jump, silence ends it (idle_timeout_s); the batches at rest before, without a plan
    id, are the pre-roll (in the bag and in the fit); a batch sent twice is recorded but
    its samples are not used twice. The track is synthetic with a known apex of 50 mm."""
    from terrain_msgs.msg import RodTrackBatch

    from terrain_jump.observation.synthetic import SyntheticJump, synthetic_track

    obs, apexes, bags = _stream_observer(ros_context, spin_in_thread, tmp_path)
    pub = obs.create_publisher(RodTrackBatch, topics.ROD_TRACK_TOPIC,
                               qos_profile(topics.ROD_TRACK_QOS))
    try:
        t, h = synthetic_track(SyntheticJump(apex_rise_m=0.05), rate_hz=1000.0,
                               noise_m=0.0002, seed=3)
        batches = [(t[i:i + 20], h[i:i + 20]) for i in range(0, t.size, 20)]
        batches.insert(20, batches[18])  # a batch again, out of order
        time.sleep(0.5)
        for k, (bt, bh) in enumerate(batches):
            # The tracker has no plan id yet for the first 0.24 s (rest, then 40 ms into
            # the push-off): the observer's pre-roll gives the fit its rest.
            msg = RodTrackBatch(plan_id="lab-jump-1" if k >= 12 else "",
                                time=list(map(float, bt)), rod_height=list(map(float, bh)))
            pub.publish(msg)
            time.sleep(0.005)
        deadline = time.monotonic() + 20.0
        while not bags and time.monotonic() < deadline:
            time.sleep(0.05)
        assert bags and apexes, "no bag or apex after the stream went silent"
        assert apexes[0].plan_id == "lab-jump-1"
        assert abs(apexes[0].apex_height - 0.05) < 5e-4
        info = bag_info(bags[0])
        counts = {x.name: x.message_count for x in info.topics}
        assert counts[topics.ROD_TRACK_TOPIC] == len(batches)  # every message recorded
        assert "lab-jump-1_unknown_0.0mm" in bags[0]
    finally:
        obs.stop()
        obs.destroy_node()


def test_a_late_batch_of_an_ended_jump_opens_no_bag_and_a_replay_does(
        ros_context: Any, spin_in_thread: Any, tmp_path: Path) -> None:
    """After a stream's jump has ended (idle_timeout_s), a camera batch of its plan that
    goes on along the camera's time axis, 2 s after the end, is a late one of that jump:
    no second bag, although the jump's actuator batches went further in time (camera
    batches have trailed them by 3 s). The same stream sent again from its first sample
    (a `bag play` of it) is a jump of its own: a second bag, with its own apex."""
    from terrain_msgs.msg import ActuatorStateBatch, RodTrackBatch

    from terrain_jump.observation.synthetic import SyntheticJump, synthetic_track

    obs, apexes, bags = _stream_observer(ros_context, spin_in_thread, tmp_path)
    pub = obs.create_publisher(RodTrackBatch, topics.ROD_TRACK_TOPIC,
                               qos_profile(topics.ROD_TRACK_QOS))
    actuator_pub = obs.create_publisher(ActuatorStateBatch, topics.ACTUATOR_STATE_TOPIC,
                                        qos_profile(topics.ACTUATOR_STATE_QOS))

    def wait_for(count: int, within_s: float) -> None:
        deadline = time.monotonic() + within_s
        while len(bags) < count and time.monotonic() < deadline:
            time.sleep(0.05)

    try:
        t, h = synthetic_track(SyntheticJump(apex_rise_m=0.05), rate_hz=1000.0,
                               noise_m=0.0002, seed=4)
        batches = [(t[i:i + 20], h[i:i + 20]) for i in range(0, t.size, 20)]

        def stream() -> None:
            for bt, bh in batches:
                pub.publish(RodTrackBatch(plan_id="lab-jump-2", time=list(map(float, bt)),
                                          rod_height=list(map(float, bh))))
                time.sleep(0.005)
            ahead = [float(t[-1]) + 0.5] * 4  # the actuator's samples, ahead of the camera's
            actuator_pub.publish(ActuatorStateBatch(
                plan_id="lab-jump-2", time=ahead, z_d=[0.0] * 4, actuator_position=[0.0] * 4,
                actuator_velocity=[0.0] * 4, motor_current=[0.0] * 4))

        time.sleep(0.5)
        stream()
        wait_for(1, 20.0)
        assert len(bags) == 1 and len(apexes) == 1, "the first jump was not recorded"
        time.sleep(2.0)  # well past the end: only its time axis says it is late
        late_t = t[-20:] + (t[-1] - t[-21])
        pub.publish(RodTrackBatch(plan_id="lab-jump-2", time=list(map(float, late_t)),
                                  rod_height=list(map(float, h[-20:]))))
        time.sleep(1.5)  # > idle_timeout_s: a bag opened for it would have been finished
        assert len(bags) == 1 and len(apexes) == 1, f"a late batch opened a bag: {bags}"
        stream()  # the replay
        wait_for(2, 20.0)
        assert len(bags) == 2 and bags[1] != bags[0], bags
        assert len(apexes) == 2 and abs(apexes[1].apex_height - 0.05) < 5e-4
        info = bag_info(bags[1])
        counts = {x.name: x.message_count for x in info.topics}
        assert counts[topics.ROD_TRACK_TOPIC] == len(batches)
    finally:
        obs.stop()
        obs.destroy_node()
