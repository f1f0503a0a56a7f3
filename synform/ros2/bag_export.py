"""``synform export``: a run folder written as a rosbag2 bag with MCAP storage (the folder
``ros2 bag record -s mcap`` writes: ``metadata.yaml`` beside the ``.mcap``), or as that one
``.mcap`` alone. rosbags writes both: CDR messages, each channel's schema its ``ros2msg``
definition text, as rosbag2 does (docs/ros2.md)."""

from __future__ import annotations

import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from synform.observe.report.run_data import RunData, load_run
from synform.ros2 import ros_types as rt
from synform.ros2.run_topics import Topic, run_messages, scenario_topics

ROSBAG2_VERSION = 9  # metadata.yaml's format version: the newest rosbags writes
_NEVER = QosTime(sec=2147483647, nsec=4294967295)  # rmw's "infinite" duration


class ExportError(ValueError):
    """An export that cannot be written; the message is one line."""


def _qos(topic: Topic) -> Qos:
    """The profile a recorder would have seen offered: reliable, keep last 10 (``/obstacles``
    transient local, so a late subscriber of a replay still gets the one message)."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if topic.latched else 10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if topic.latched else QosDurability.VOLATILE,
        deadline=_NEVER,
        lifespan=_NEVER,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_NEVER,
        avoid_ros_namespace_conventions=False,
    )


@dataclass(frozen=True)
class ExportSummary:
    path: Path  # the bag folder or the .mcap file
    counts: dict[str, int]  # messages per topic
    plans: bool  # the run folder had plans/ (so the bag has /<robot>/plan)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _write_bag(run: RunData, bag_dir: Path) -> dict[str, int]:
    topics = scenario_topics(run.scenario, plans=run.plans is not None)
    counts: Counter[str] = Counter()
    store = rt.typestore()
    with Writer(bag_dir, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP) as bag:
        conns = {
            t.name: bag.add_connection(
                t.name, t.msgtype, typestore=store, offered_qos_profiles=[_qos(t)]
            )
            for t in topics
        }
        for t_ns, topic, msg in run_messages(run):
            bag.write(conns[topic], t_ns, rt.serialize(msg))
            counts[topic] += 1
    return {t.name: counts[t.name] for t in topics}


def _clear(out: Path, force: bool) -> None:
    if not out.exists():
        return
    if not force:
        raise ExportError(f"{out}: already exists (pass --force to replace it)")
    if out.is_dir():
        shutil.rmtree(out)
    else:
        out.unlink()


def export_rosbag2(run_dir: Path, bag_dir: Path, force: bool = False) -> ExportSummary:
    """Write ``run_dir`` as the rosbag2 folder ``bag_dir`` (refused if it exists, unless
    ``force``). Raises RunFolderError for a run folder it cannot read."""
    run = load_run(run_dir)  # a bad run folder fails before anything is removed
    _clear(bag_dir, force)
    return ExportSummary(bag_dir, _write_bag(run, bag_dir), run.plans is not None)


def export_mcap(run_dir: Path, mcap_file: Path, force: bool = False) -> ExportSummary:
    """Write ``run_dir`` as one ``.mcap`` file: the bag's own MCAP (it holds rosbag2's
    metadata as an MCAP metadata record, so ``ros2 bag`` can still read it alone)."""
    run = load_run(run_dir)
    _clear(mcap_file, force)
    mcap_file.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=mcap_file.parent) as tmp:
        bag_dir = Path(tmp) / mcap_file.stem
        counts = _write_bag(run, bag_dir)
        (written,) = bag_dir.glob("*.mcap")
        written.replace(mcap_file)
    return ExportSummary(mcap_file, counts, run.plans is not None)
