"""Repair of bags cut short: a real writer process killed with SIGKILL, and files cut at
known chunk boundaries; the repaired bag reads with rosbags and with mcap."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from terrain_jump import topics
from terrain_jump.bags.errors import BagCorruptError, BagTruncatedError
from terrain_jump.bags.reader import bag_info, read_messages
from terrain_jump.bags.repair import repair_bag
from terrain_jump.bags.writer import JumpBagWriter, suite_topics

from .conftest import extra_topics, jump_messages, write_jump_bag

# The child writes the jump's messages, flushing after every 5th and reporting how many
# were flushed (and the file size then); after the last report it writes 3 more without
# a flush, says so, and waits to be killed.
_CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[2])
from conftest_for_child import messages, specs
from terrain_jump.bags.writer import JumpBagWriter
writer = JumpBagWriter(sys.argv[1], specs(), flush_interval_s=3600.0).open()
sent = messages()
for i, (topic, t_ns, data) in enumerate(sent[:30], start=1):
    writer.write(topic, data, t_ns)
    if i % 5 == 0:
        writer.flush()
        print(json.dumps({"flushed": i}), flush=True)
for topic, t_ns, data in sent[30:33]:
    writer.write(topic, data, t_ns)
print(json.dumps({"unflushed": 3}), flush=True)
time.sleep(600)
"""


@pytest.fixture
def child_helpers(tmp_path: Path) -> Path:
    """The messages of conftest, importable by the child process."""
    folder = tmp_path / "child"
    folder.mkdir()
    (folder / "conftest_for_child.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent.parent.parent)!r})\n"
        "from core.bags.conftest import jump_messages, extra_topics\n"
        "from terrain_jump.bags.writer import suite_topics\n"
        "def messages():\n    return jump_messages()\n"
        "def specs():\n    return suite_topics(extra_topics())\n")
    return folder


def test_a_writer_killed_with_sigkill_repairs_to_its_last_flushed_chunk(
        tmp_path: Path, child_helpers: Path) -> None:
    bag = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(bag), str(child_helpers)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    flushed = 0
    try:
        assert child.stdout is not None
        for line in child.stdout:
            report = json.loads(line)
            if "flushed" in report:
                flushed = report["flushed"]
            else:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=60)
    assert child.returncode == -signal.SIGKILL, child.stderr.read() if child.stderr else ""
    assert flushed == 30
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagTruncatedError, match="bag repair"):
        bag_info(bag)

    result = repair_bag(bag)
    assert result.repaired and result.messages_recovered == flushed
    assert result.damaged_file is not None and result.damaged_file.is_file()
    sent = jump_messages()[:flushed]
    got = list(read_messages(bag))
    assert [(m.topic, m.log_time_ns, m.data) for m in got] == sent
    info = bag_info(bag)
    assert info.message_count == flushed and info.version == 9
    assert sum(t.message_count for t in info.topics) == flushed
    qos = {t.name: t.offered_qos_profiles[0] for t in info.topics}
    assert qos[topics.ROD_TRACK_TOPIC]["depth"] == topics.ROD_TRACK_QOS["depth"]
    assert qos[topics.JUMP_PLAN_TOPIC]["durability"] == "transient_local"
    with open(bag / f"{bag.name}.mcap", "rb") as stream:
        decoded = list(make_reader(stream, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert len(decoded) == flushed
    assert repair_bag(bag).repaired is False  # whole now: a second repair changes nothing


def _bag_with_known_chunks(path: Path) -> tuple[list[tuple[int, int]], list]:
    """A bag flushed after every 4th message: (file size, messages flushed) at each flush."""
    sent = jump_messages(6)
    marks = []
    with JumpBagWriter(path, suite_topics(extra_topics()), flush_interval_s=3600.0) as w:
        for i, (topic, t_ns, data) in enumerate(sent, start=1):
            w.write(topic, data, t_ns)
            if i % 4 == 0:
                w.flush()
                marks.append(((path / f"{path.name}.mcap").stat().st_size, i))
    return marks, sent


@pytest.mark.parametrize("mark", [0, 1, 3])
@pytest.mark.parametrize("past_bytes", [0, 17, 2000])
def test_bytes_cut_off_repair_to_the_last_complete_chunk(tmp_path: Path, mark: int,
                                                          past_bytes: int) -> None:
    bag = tmp_path / "cut"
    marks, sent = _bag_with_known_chunks(bag)
    size, flushed = marks[mark]
    next_size = marks[mark + 1][0]
    assert size + past_bytes < next_size  # the cut lies inside the next chunk
    mcap = bag / "cut.mcap"
    mcap.write_bytes(mcap.read_bytes()[: size + past_bytes])
    result = repair_bag(bag)
    assert result.messages_recovered == flushed
    got = list(read_messages(bag))
    assert [(m.topic, m.log_time_ns, m.data) for m in got] == sent[:flushed]
    # the old metadata.yaml (which counted every message) was kept aside, not trusted
    assert (bag / "metadata.yaml.damaged").is_file()
    assert bag_info(bag).message_count == flushed


def test_nothing_flushed_and_not_mcap_are_clear_errors(tmp_path: Path) -> None:
    bag = tmp_path / "early"
    marks, _ = _bag_with_known_chunks(bag)
    mcap = bag / "early.mcap"
    whole = mcap.read_bytes()
    mcap.write_bytes(whole[: marks[0][0] // 2])  # inside the first chunk
    (bag / "metadata.yaml").unlink()
    with pytest.raises(BagTruncatedError, match="no complete chunk"):
        repair_bag(bag)
    assert mcap.read_bytes() == whole[: marks[0][0] // 2]  # left as it was
    mcap.write_bytes(b"not an mcap file at all")
    with pytest.raises(BagCorruptError, match="not an MCAP file"):
        repair_bag(bag)


def test_a_whole_bag_is_left_alone(tmp_path: Path) -> None:
    bag = tmp_path / "whole"
    write_jump_bag(bag, n_batches=2)
    before = sorted((p.name, p.read_bytes()) for p in bag.iterdir())
    result = repair_bag(bag)
    assert not result.repaired and result.messages_recovered == 0
    assert sorted((p.name, p.read_bytes()) for p in bag.iterdir()) == before
    assert os.listdir(tmp_path) == ["whole"]  # no work directory left behind


_TIMED_CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[2])
from conftest_for_child import messages, specs
from terrain_jump.bags.writer import JumpBagWriter
writer = JumpBagWriter(sys.argv[1], specs(), flush_interval_s=0.02).open()
for i, (topic, t_ns, data) in enumerate(messages(), start=1):
    time.sleep(0.03)  # longer than the flush interval: every write ends with a flush
    writer.write(topic, data, t_ns)
    print(json.dumps({"written": i}), flush=True)
time.sleep(600)
"""


@pytest.mark.timing  # the writer's flush interval against the child's pace
def test_the_timed_flush_alone_keeps_a_killed_recording(tmp_path: Path,
                                                        child_helpers: Path) -> None:
    """No explicit flush: the writer's own flush interval bounds what a SIGKILL loses."""
    bag = tmp_path / "timed"
    child = subprocess.Popen([sys.executable, "-c", _TIMED_CHILD, str(bag),
                              str(child_helpers)], stdout=subprocess.PIPE, text=True)
    written = 0
    try:
        assert child.stdout is not None
        for line in child.stdout:
            written = json.loads(line)["written"]
            if written == 8:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=60)
    result = repair_bag(bag)
    # everything reported written was flushed; at most the write in flight besides
    assert written <= result.messages_recovered <= written + 1
    got = [(m.topic, m.log_time_ns, m.data) for m in read_messages(bag)]
    assert got == jump_messages()[: result.messages_recovered]


_FULL_DISK_CHILD = """
import json, resource, signal, sys
sys.path.insert(0, sys.argv[2])
from conftest_for_child import messages, specs
from terrain_jump.bags.errors import BagWriteError
from terrain_jump.bags.writer import JumpBagWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, resource.RLIM_INFINITY))
writer = JumpBagWriter(sys.argv[1], specs(), flush_interval_s=3600.0).open()
flushed = 0
try:
    for i, (topic, t_ns, data) in enumerate(messages() * 20, start=1):
        writer.write(topic, data, 1_797_000_000_000_000_000 + i * 1000)  # increasing
        if i % 5 == 0:
            writer.flush()
            flushed = i
except BagWriteError as exc:
    print(json.dumps({"error": str(exc), "flushed": flushed}), flush=True)
try:
    writer.close()
except BagWriteError as exc:
    print(json.dumps({"close_error": str(exc)}), flush=True)
"""


def test_a_full_disk_is_a_clear_error_and_keeps_what_was_flushed(
        tmp_path: Path, child_helpers: Path) -> None:
    """The file size limit of a child process stands in for a full disk (EFBIG, as ENOSPC)."""
    bag = tmp_path / "full"
    result = subprocess.run([sys.executable, "-c", _FULL_DISK_CHILD, str(bag),
                             str(child_helpers)], capture_output=True, text=True, timeout=120)
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert lines and "error" in lines[0], result.stderr
    assert lines[0]["error"].startswith(f"cannot write the bag {bag}: File too large")
    flushed = lines[0]["flushed"]
    assert flushed >= 5
    repaired = repair_bag(bag)
    assert repaired.messages_recovered >= flushed
    sent = (jump_messages() * 20)[:repaired.messages_recovered]
    got = [(m.topic, m.data) for m in read_messages(bag)]
    assert got == [(topic, data) for topic, _, data in sent]
