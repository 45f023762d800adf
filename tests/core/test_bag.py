"""isp_core.bag: rosbag2 MCAP writing/reading, checked against the independent rosbags reader."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from isp_core.bag import BagError, BagReader, BagWriter, make_qos, recover
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from isp_core import bag

TS = get_typestore(Stores.ROS2_JAZZY)
F64 = "std_msgs/msg/Float64MultiArray"


def _f64(values: list[float]) -> bytes:
    t = TS.types
    msg = t[F64](
        layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
        data=np.asarray(values, dtype=np.float64),
    )
    return bytes(TS.serialize_cdr(msg, F64))


def _write(path: Path, n: int, compression: str = "zstd", chunk: int = 1 << 20) -> Path:
    with BagWriter(path, compression=compression, chunk_size_bytes=chunk) as w:
        w.add_topic("/a", F64, [make_qos(7)])
        w.add_topic("/b", F64, [make_qos(3, reliability="best_effort")])
        for k in range(n):
            w.write("/a", _f64([float(k)]), log_time_ns=k * 1_000_000)
            if k % 2 == 0:
                w.write("/b", _f64([float(-k)]), log_time_ns=k * 1_000_000 + 1)
    return path


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize("compression", bag.COMPRESSIONS)
def test_roundtrip_read_by_rosbags(tmp_path: Path, compression: str) -> None:
    path = _write(tmp_path / "b1", 50, compression)
    with Reader(path) as r:  # the independent reader checks metadata.yaml and the MCAP
        assert r.message_count == 75
        conns = {c.topic: c for c in r.connections}
        assert conns["/a"].msgtype == F64 and conns["/a"].msgcount == 50
        qos = conns["/b"].ext.offered_qos_profiles[0]
        assert qos.depth == 3 and qos.reliability.name == "BEST_EFFORT"
        got = [
            TS.deserialize_cdr(raw, c.msgtype).data[0] for c, _, raw in r.messages([conns["/a"]])
        ]
    assert got == [float(k) for k in range(50)]
    with BagReader(path) as ours:
        assert ours.topics["/a"].message_count == 50
        assert ours.start_ns == 0 and ours.end_ns == 49_000_000
        vals = [m.data[0] for t, _, m in ours.decoded(["/b"])]
    assert vals == [float(-k) for k in range(0, 50, 2)]


def test_metadata_is_rosbag2_v9(tmp_path: Path) -> None:
    import yaml

    path = _write(tmp_path / "meta", 4)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["meta_0.mcap"]
    assert info["message_count"] == 6
    topic = info["topics_with_message_count"][0]["topic_metadata"]
    assert topic["type_description_hash"].startswith("RIHS01_")
    assert topic["offered_qos_profiles"][0]["history"] == "keep_last"


def test_definition_has_dependencies_in_rosbag2_layout() -> None:
    text = bag.message_definition("sensor_msgs/msg/Imu")
    share = next(d for d in bag.share_dirs() if (d / "sensor_msgs/msg/Imu.msg").is_file())
    assert text.startswith((share / "sensor_msgs/msg/Imu.msg").read_text())
    blocks = text.split("=" * 80 + "\n")
    heads = [b.splitlines()[0] for b in blocks[1:]]
    assert heads == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/Vector3",
    ]


def test_definition_decodes_rosbags_serialized_message(tmp_path: Path) -> None:
    t = TS.types
    imu = t["sensor_msgs/msg/Imu"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=7), frame_id="f"
        ),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9),
        angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.5, y=-1.5, z=2.5),
        angular_velocity_covariance=np.arange(9.0),
        linear_acceleration=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.8),
        linear_acceleration_covariance=np.zeros(9),
    )
    with BagWriter(tmp_path / "imu") as w:
        w.add_topic("/imu", "sensor_msgs/msg/Imu", [make_qos(1)])
        w.write("/imu", bytes(TS.serialize_cdr(imu, "sensor_msgs/msg/Imu")), 5)
    with BagReader(tmp_path / "imu") as r:
        (_, _, m), *_ = list(r.decoded())
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (3, 7, "f")
    assert (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (0.5, -1.5, 2.5)
    assert list(m.angular_velocity_covariance) == list(np.arange(9.0))


def test_foreign_file_rejected(tmp_path: Path) -> None:
    f = tmp_path / "x.mcap"
    f.write_text("hello, not a bag\n" * 10)
    before = _sha(f)
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(f)
    with pytest.raises(BagError, match="not an MCAP file"):
        recover(f, tmp_path / "out")
    assert _sha(f) == before


def test_truncated_file_says_how_to_recover_and_recover_keeps_chunks(tmp_path: Path) -> None:
    path = _write(tmp_path / "t", 4000, "lz4", chunk=4096)
    mcap = path / "t_0.mcap"
    data = mcap.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(data[: len(data) * 2 // 3])  # a killed recorder
    before = _sha(cut / "cut_0.mcap")
    with pytest.raises(BagError, match="recover"):
        BagReader(cut)  # no metadata.yaml
    with pytest.raises(BagError, match="recover"):
        BagReader(cut / "cut_0.mcap")  # no footer
    res = recover(cut, tmp_path / "fixed")
    assert _sha(cut / "cut_0.mcap") == before  # input untouched
    assert res.truncated and res.chunk_count > 0
    with Reader(tmp_path / "fixed") as r:
        conns = {c.topic: c for c in r.connections}
        got = [TS.deserialize_cdr(raw, F64).data[0] for _, _, raw in r.messages([conns["/a"]])]
        total = r.message_count
    n = len(got)
    assert 0 < n < 4000 and got == [float(k) for k in range(n)]  # a contiguous prefix
    assert res.message_count == total
    with pytest.raises(BagError, match="exists"):
        recover(cut, tmp_path / "fixed")


def test_corrupt_chunk_detected(tmp_path: Path) -> None:
    path = _write(tmp_path / "c", 2000, "none", chunk=4096)
    mcap = path / "c_0.mcap"
    data = bytearray(mcap.read_bytes())
    i = data.find(b"\x00\x00\xf0?")  # inside a message payload (1.0 as float64)
    data[i + 100 : i + 140] = b"\xff" * 40
    mcap.write_bytes(bytes(data))
    before = _sha(mcap)
    with pytest.raises(BagError), BagReader(path) as r:
        list(r.messages())
    res = recover(path, tmp_path / "c2")
    assert res.skipped_chunks >= 1
    assert _sha(mcap) == before


def test_writer_refuses_existing_dir_and_bad_options(tmp_path: Path) -> None:
    path = _write(tmp_path / "e", 2)
    with pytest.raises(ValueError, match="not empty"):
        BagWriter(path)
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "z", compression="gzip")
    with pytest.raises(ValueError, match="no definition"):
        BagWriter(tmp_path / "q").add_topic("/x", "nope_msgs/msg/Nothing")


def test_require_reports_missing_and_wrong_type(tmp_path: Path) -> None:
    path = _write(tmp_path / "r", 2)
    with BagReader(path) as r:
        with pytest.raises(BagError, match="not in the bag"):
            r.require("/c")
        with pytest.raises(BagError, match="expected sensor_msgs/msg/Imu"):
            r.require("/a", "sensor_msgs/msg/Imu")
