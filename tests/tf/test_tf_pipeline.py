"""Transforms taken from the recording, through the real CLI: a moving laser, clouds, missing and late tf."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recordings import (
    ROS1_STORE,
    ROS2_STORE,
    SCAN,
    Scan,
    _scan_message,
    _write_bag1,
    _write_bag2,
    _write_mcap,
    decode_scan,
    output_name,
    read_back,
)

from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import parse_chain
from scanbatch.job.tf_stage import TfOptions, TfStage

TFM = "tf2_msgs/msg/TFMessage"
CLOUD = "sensor_msgs/msg/PointCloud2"
S = 1_000_000_000
T0 = 1_700_000_000  # s
LASER = (0.25, -0.05, 0.3, 0.4)  # base_link -> laser: x, y, z, yaw
BEAMS = 181
RATE = 40.0
INCREMENT = np.float32(1.0 / RATE / BEAMS)

BOX_CHAIN = """scan_filter_chain:
- name: body
  type: laser_filters/LaserScanBoxFilter
  params: {box_frame: base_link, min_x: -0.3, max_x: 0.6, min_y: -0.4, max_y: 0.4, min_z: -1.0, max_z: 1.0}
"""
RANGE_CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.2}
"""


def base_pose(t: float) -> tuple[float, float, float]:
    """odom -> base_link at t (s after T0): x, y, yaw."""
    return 0.8 * t + 0.1 * math.sin(3 * t), 0.3 * math.sin(t), 0.9 * t


def stamped(store, parent, child, t_ns, x, y, z, yaw):
    T = store.types
    extra = {"seq": 0} if store is ROS1_STORE else {}
    header = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // S, nanosec=t_ns % S), frame_id=parent, **extra
    )
    return T["geometry_msgs/msg/TransformStamped"](
        header=header,
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        ),
    )


def moving_recording(
    path: Path,
    family: str,
    seconds: float = 2.0,
    tf_rate: float = 50.0,
    tf_topic: str = "/tf",
    static: bool = True,
    tf_delay: float = 0.0,
    chunk_size: int = 16 * 1024,
    zero_stamps: bool = False,
    scan_delay: float = 0.005,
) -> tuple[Path, list[Scan], dict]:
    """A laser on a base driving through odom: /tf odom->base_link at ``tf_rate``, /tf_static base_link->laser.

    Scans are logged at their stamp + ``scan_delay``, transforms at their stamp + ``tf_delay``. MCAP chunks
    are small, so that scanbatch copies many of them whole and takes their scans and transforms out.
    ``zero_stamps``: the scans are stamped 0 with time_increment 0 (logged when they would have been).
    """
    encoding = "ros1" if family in ("rosbag1", "mcap-ros1") else "cdr"
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    rng = np.random.default_rng(3)
    messages = []
    if static:
        tf = stamped(store, "base_link", "laser", T0 * S, *LASER)
        messages.append(("/tf_static", TFM, T0 * S, store.types[TFM](transforms=[tf])))
    samples = {}
    for k in range(int(seconds * tf_rate) + 2):
        t_ns = T0 * S + round(k * S / tf_rate)
        x, y, yaw = base_pose(k / tf_rate)
        samples[t_ns] = (x, y, yaw)
        tf = stamped(store, "odom", "base_link", t_ns, x, y, 0.0, yaw)
        messages.append((tf_topic, TFM, t_ns + round(tf_delay * S), store.types[TFM](transforms=[tf])))
    scans = []
    for k in range(int(seconds * RATE)):
        t_ns = T0 * S + 10_000_000 + round(k * S / RATE)
        ranges = rng.uniform(0.1, 6.0, BEAMS).astype(np.float32)
        ranges[rng.integers(0, BEAMS, 10)] = np.nan
        scan = Scan(
            ranges=ranges.tolist(),
            intensities=rng.uniform(0, 1000, BEAMS).astype(np.float32).tolist(),
            angle_min=float(np.float32(-math.pi / 2)),
            angle_max=float(np.float32(math.pi / 2)),
            angle_increment=float(np.float32(math.pi / (BEAMS - 1))),
            time_increment=0.0 if zero_stamps else float(INCREMENT),
            scan_time=1 / RATE,
            range_min=0.05,
            range_max=5.5,
            sec=0 if zero_stamps else t_ns // S,
            nsec=0 if zero_stamps else t_ns % S,
            frame_id="laser",
            seq=k,
        )
        scans.append(scan)
        messages.append(("/scan", SCAN, t_ns + round(scan_delay * S), _scan_message(scan, store)))
    messages.sort(key=lambda m: m[2])
    if family.startswith("mcap"):
        _write_mcap(path, messages, encoding, chunk_size)
    elif family == "rosbag1":
        _write_bag1(path, messages, "none")
    else:
        _write_bag2(path, messages, "sqlite3" if family.endswith("sqlite3") else "mcap")
    return path, scans, samples


def odom_from_base_at(samples: dict, t_ns: int) -> tuple[float, float, float]:
    """tf2's interpolation of the recorded samples, yaw-only rotations: x, y and yaw linear in time."""
    stamps = np.array(sorted(samples))
    values = np.array([samples[s] for s in stamps])
    return tuple(float(np.interp(t_ns, stamps, values[:, k])) for k in range(3))


def expected_cloud(scan, samples) -> np.ndarray:
    """(x, y, z, intensity, index) per projected beam, in odom: an independent numpy laser_geometry."""
    n = len(scan.ranges)
    ranges = np.array(scan.ranges, np.float32)
    keep = (ranges < np.float32(scan.range_max)) & (ranges >= np.float32(scan.range_min))
    angles = np.float64(np.float32(scan.angle_min)) + np.arange(n) * np.float64(np.float32(scan.angle_increment))
    lx = (ranges.astype(np.float64) * np.cos(angles)).astype(np.float32).astype(np.float64)
    ly = (ranges.astype(np.float64) * np.sin(angles)).astype(np.float32).astype(np.float64)
    stamp = scan.sec * S + scan.nsec
    end = stamp + round(float(np.float32(np.float32(n - 1) * np.float32(scan.time_increment))) * 1e9)

    def odom_from_laser(t_ns):
        bx, by, byaw = odom_from_base_at(samples, t_ns)
        lx0, ly0, lz0, lyaw = LASER
        c, s = math.cos(byaw), math.sin(byaw)
        return bx + c * lx0 - s * ly0, by + s * lx0 + c * ly0, lz0, byaw + lyaw

    x0, y0, z0, a0 = odom_from_laser(stamp)
    x1, y1, z1, a1 = odom_from_laser(end)
    r = np.arange(n) / (n - 1.0)
    a = a0 + r * (a1 - a0)  # slerp of yaw-only rotations
    tx, ty = (1 - r) * x0 + r * x1, (1 - r) * y0 + r * y1
    px = np.cos(a) * lx - np.sin(a) * ly + tx
    py = np.sin(a) * lx + np.cos(a) * ly + ty
    pz = np.full(n, (1 - r) * z0 + r * z1)
    table = np.stack([px, py, pz, np.array(scan.intensities), np.arange(n)], axis=1)
    return table[keep]


def read_clouds(path: Path, family: str, topic: str = "/cloud"):
    encoding = "ros1" if family in ("rosbag1", "mcap-ros1") else "cdr"
    out = []
    for m in sorted((m for m in read_back(path) if m.topic == topic), key=lambda m: m.log_time):
        msg = (
            ROS1_STORE.deserialize_ros1(m.data, CLOUD)
            if encoding == "ros1"
            else ROS2_STORE.deserialize_cdr(m.data, CLOUD)
        )
        out.append((m.log_time, msg))
    return out


def cloud_table(msg) -> np.ndarray:
    names = [f.name for f in msg.fields]
    formats = {7: "<f4", 5: "<i4"}
    dtype = np.dtype(
        {
            "names": names,
            "formats": [formats[f.datatype] for f in msg.fields],
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_step,
        }
    )
    data = np.frombuffer(bytes(msg.data), dtype)
    return np.stack([data[n].astype(np.float64) for n in names], axis=1)


@pytest.mark.parametrize("family", ["mcap", "mcap-ros1", "rosbag1", "rosbag2", "rosbag2-sqlite3"])
def test_clouds_of_a_moving_laser_match_numpy(family, tmp_path, run_cli):
    source, scans, samples = moving_recording(tmp_path / output_name(family.split("-")[0], "in"), family)
    chain = tmp_path / "chain.yaml"
    chain.write_text(RANGE_CHAIN)
    output = tmp_path / output_name(family.split("-")[0], "out")
    result = run_cli(
        "filter", source, output, "--chain", chain, "--cloud-topic", "/cloud", "--cloud-frame", "odom", "--json"
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["topics"][0]["clouds_out"] == len(scans) and summary["topics"][0]["clouds_failed"] == 0
    clouds = read_clouds(output, family)
    scan_times = [s.sec * S + s.nsec + 5_000_000 for s in scans]
    assert [t for t, _ in clouds] == scan_times  # the scan's log time
    for (_, msg), scan in zip(clouds, scans, strict=True):
        assert msg.header.frame_id == "odom" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (
            scan.sec,
            scan.nsec,
        )
        assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "index"]
        assert msg.height == 1 and msg.point_step == 20 and not msg.is_bigendian and not msg.is_dense
        filtered = np.array(scan.ranges, np.float32)
        filtered[filtered <= np.float32(0.2)] = 0.0  # the range filter's Noetic default replacement
        want = expected_cloud(Scan(**{**scan.__dict__, "ranges": filtered.tolist()}), samples)
        got = cloud_table(msg)
        assert got.shape == want.shape
        np.testing.assert_array_equal(got[:, 4], want[:, 4])
        np.testing.assert_allclose(got[:, :3], want[:, :3], rtol=0, atol=2e-6)
        np.testing.assert_array_equal(got[:, 3], want[:, 3].astype(np.float32))


@pytest.mark.parametrize("family", ["mcap", "rosbag1", "rosbag2-sqlite3"])
def test_box_on_a_moving_laser_and_batch_independence(family, tmp_path, run_cli):
    source, scans, _ = moving_recording(tmp_path / output_name(family.split("-")[0], "in"), family)
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN)
    outputs = []
    for size in (1, 7, 256):
        output = tmp_path / output_name(family.split("-")[0], f"out{size}")
        args = ["--cloud-topic", "/cloud", "--cloud-frame", "odom", "--batch-size", str(size), "--quiet"]
        if family.endswith("sqlite3"):  # sqlite3 to sqlite3: the table is copied inside sqlite, scans and tf read
            args += ["--storage", "sqlite3"]
        result = run_cli("filter", source, output, "--chain", chain, *args)
        assert result.exit_code == 0, result.output
        outputs.append(sorted((m.topic, m.log_time, m.data) for m in read_back(output)))
    assert outputs[0] == outputs[1] == outputs[2]
    filtered = [
        decode_scan(d, "ros1" if family == "rosbag1" else "cdr") for t, _, d in outputs[0] if t == "/scan_filtered"
    ]
    assert len(filtered) == len(scans)
    removed = sum(int(np.isnan(f.ranges).sum() - np.isnan(np.array(s.ranges)).sum()) for f, s in zip(filtered, scans))
    assert removed > 0


@pytest.mark.parametrize("family", ["mcap", "rosbag1"])
def test_scans_stamped_zero_take_the_latest_transforms_of_their_arrival(family, tmp_path, run_cli):
    """tf2's time 0: the newest odom sample logged before the scan, whatever the batch size."""
    source, scans, samples = moving_recording(
        tmp_path / output_name(family, "in"), family, zero_stamps=True, scan_delay=0.004
    )
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN.replace("box_frame: base_link", "box_frame: odom"))
    outputs = []
    for size in (1, 5, 256):
        output = tmp_path / output_name(family, f"out{size}")
        args = ["--cloud-topic", "/cloud", "--cloud-frame", "odom", "--batch-size", str(size), "--json"]
        result = run_cli("filter", source, output, "--chain", chain, *args)
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["topics"][0]["scans_out"] == len(scans)
        outputs.append(sorted((m.topic, m.log_time, m.data) for m in read_back(output)))
    assert outputs[0] == outputs[1] == outputs[2]
    encoding = "ros1" if family == "rosbag1" else "cdr"
    filtered = [(t, decode_scan(d, encoding)) for topic, t, d in outputs[0] if topic == "/scan_filtered"]
    clouds = read_clouds(tmp_path / output_name(family, "out1"), family)
    removed = 0
    for (log_time, out), (_, msg), scan in zip(filtered, clouds, scans, strict=True):
        latest = max(t for t in samples if t <= log_time)  # /tf is logged at its stamps
        assert (
            (out.header.stamp.sec, out.header.stamp.nanosec)
            == (0, 0)
            == (msg.header.stamp.sec, msg.header.stamp.nanosec)
        )
        at_latest = {**scan.__dict__, "sec": latest // S, "nsec": latest % S}
        want = expected_cloud(Scan(**{**at_latest, "ranges": list(out.ranges)}), samples)  # the kept beams
        np.testing.assert_allclose(cloud_table(msg)[:, :3], want[:, :3], rtol=0, atol=2e-6)
        points = expected_cloud(Scan(**at_latest), samples)  # every projectable beam of the input
        inside = (np.abs(points[:, 0] - 0.15) < 0.45) & (np.abs(points[:, 1]) < 0.4)
        near = (np.abs(np.abs(points[:, 0] - 0.15) - 0.45) < 1e-5) | (np.abs(np.abs(points[:, 1]) - 0.4) < 1e-5)
        gone = np.isnan(np.array(out.ranges))[points[:, 4].astype(int)]
        assert (gone == inside)[~near].all()
        removed += int(gone.sum())
    assert removed > 0


def test_late_transforms_are_waited_for_and_missing_ones_reported(tmp_path, run_cli):
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN.replace("box_frame: base_link", "box_frame: odom"))
    # /tf logged 0.5 s after its stamps: every scan waits for it, within laser_filters' 1 s
    source, scans, _ = moving_recording(tmp_path / "late.mcap", "mcap", tf_delay=0.5)
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["topics"][0]["scans_out"] == len(scans)
    # 1.5 s late: the scans give up waiting, fail, and the run says why
    source, scans, _ = moving_recording(tmp_path / "later.mcap", "mcap", tf_delay=1.5)
    result = run_cli("filter", source, tmp_path / "out2.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    topic = summary["topics"][0]
    assert topic["scans_dropped"] == len(scans)  # each scan's transforms come 1.5 s after it
    assert topic["filters"][0]["scans_failed"] == topic["scans_dropped"]
    failures = summary["transforms"]["lookup_failures"]
    assert sum(failures.values()) == topic["scans_dropped"]
    assert "LaserScanBoxFilter: no transform odom -> base_link at the scan's time (after its newest sample)" in failures
    result = run_cli("filter", source, tmp_path / "out3.mcap", "--chain", chain, "--tf-wait", "2")
    assert result.exit_code == 0 and "0 dropped" in result.stderr
    result = run_cli("filter", source, tmp_path / "out4.mcap", "--chain", chain)
    assert result.exit_code == 0 and "scans failed: LaserScanBoxFilter: no transform odom -> base_link" in result.stderr
    assert 'scans failed: LaserScanBoxFilter: frame "odom" does not exist' in result.stderr  # before any /tf


def test_a_scan_without_its_transform_is_dropped_not_fatal(tmp_path, run_cli):
    source, scans, _ = moving_recording(tmp_path / "in.bag", "rosbag1", static=False)  # no base_link -> laser
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN)
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert f"{len(scans)} dropped" in result.stderr and '"laser"' in result.stderr
    assert not [m for m in read_back(output) if m.topic == "/scan_filtered"]
    # --static-transform supplies it
    output = tmp_path / "out2.bag"
    result = run_cli(
        "filter",
        source,
        output,
        "--chain",
        chain,
        "--json",
        "--static-transform",
        "base_link",
        "laser",
        *map(str, (LASER[0], LASER[1], LASER[2], LASER[3], 0, 0)),
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["topics"][0]["scans_out"] == len(scans)


def test_renamed_tf_topic_and_option_errors(tmp_path, run_cli):
    source, scans, _ = moving_recording(tmp_path / "in.mcap", "mcap", tf_topic="/robot/tf")
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN.replace("box_frame: base_link", "box_frame: odom"))
    result = run_cli("filter", source, tmp_path / "a.mcap", "--chain", chain, "--json")
    assert json.loads(result.stdout)["topics"][0]["scans_out"] == 0  # /tf is absent: odom is unknown
    result = run_cli("filter", source, tmp_path / "b.mcap", "--chain", chain, "--json", "--tf-topic", "/robot/tf")
    assert json.loads(result.stdout)["topics"][0]["scans_out"] == len(scans)
    for args, message in [
        (["--tf-topic", "/nope"], "TF topic /nope is not in the recording"),
        (["--tf-topic", "/scan"], "topic /scan holds"),
        (["--cloud-topic", "/cloud"], "--cloud-topic needs --cloud-frame"),
        (["--cloud-frame", "odom"], "--cloud-frame needs --cloud-topic"),
        (["--cloud-topic", "/robot/tf", "--cloud-frame", "odom"], "already has topic /robot/tf"),
        (["--cloud-topic", "/scan_filtered", "--cloud-frame", "odom"], "already has topic /scan_filtered"),
        (["--static-transform", "a", "a", "0", "0", "0", "0", "0", "0"], "two different frame names"),
        (["--static-transform", "a", "b", "nan", "0", "0", "0", "0", "0"], "finite"),
    ]:
        output = tmp_path / "err.mcap"
        result = run_cli("filter", source, output, "--chain", chain, *args)
        assert result.exit_code == 2, (args, result.output)
        assert message in result.stderr and result.stderr.count("\n") == 1, result.stderr
        assert not output.exists()


def test_stdin_stream_with_transforms(tmp_path):
    source, scans, _ = moving_recording(tmp_path / "in.mcap", "mcap")
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "scanbatch",
            "filter",
            "-",
            "-",
            "--chain",
            str(chain),
            "--cloud-topic",
            "/cloud",
            "--cloud-frame",
            "odom",
            "--quiet",
        ],
        input=source.read_bytes(),
        capture_output=True,
    )
    assert done.returncode == 0, done.stderr
    (tmp_path / "out.mcap").write_bytes(done.stdout)
    assert len(read_clouds(tmp_path / "out.mcap", "mcap")) == len(scans)


def test_a_chain_without_frame_aware_filters_pays_nothing(tmp_path):
    def stage(chain: str, **tf) -> TfStage | None:
        return TfStage.create(TfOptions(**tf), ChainSet({None: parse_chain(chain, "c.yaml")}))

    assert stage(RANGE_CHAIN) is None
    assert stage(BOX_CHAIN) is not None
    assert stage(RANGE_CHAIN, cloud_frame="odom", cloud_topics={None: "/c"}) is not None


def test_cloud_definitions_match_the_rosbags_type_stores():
    from rosbags.typesys import Stores, get_typestore

    from scanbatch.tf.cloud import _definition

    latest, noetic = get_typestore(Stores.LATEST), get_typestore(Stores.ROS1_NOETIC)
    assert _definition(False) == (latest.generate_msgdef(CLOUD, ros_version=2)[0], latest.hash_rihs01(CLOUD))
    assert _definition(True) == noetic.generate_msgdef(CLOUD, ros_version=1)
    assert _definition(True)[1] == "1158d486dd51d683ce2f1be655c3c181"


@pytest.mark.parametrize("encoding", ["ros1", "cdr"])
def test_cloud_payloads_without_intensities_decode_with_rosbags(encoding):
    from tf_scans import make_batch, random_scan

    from scanbatch.tf.buffer import TransformBuffer
    from scanbatch.tf.cloud import encode_clouds
    from scanbatch.tf.project import project

    rows = [random_scan(np.random.default_rng(k), 30, nsec=k, frame="laser") for k in range(3)]
    batch = make_batch(rows)
    batch.seq[:] = [5, 6, 7]
    points = project(batch, "laser", TransformBuffer(), "ros1")
    points.ok[1] = False
    payloads = encode_clouds(batch, points, "a_frame_name_of_odd_length", encoding)
    assert payloads[1] is None
    for i in (0, 2):
        data = payloads[i]
        msg = (
            ROS1_STORE.deserialize_ros1(data, CLOUD) if encoding == "ros1" else ROS2_STORE.deserialize_cdr(data, CLOUD)
        )
        assert [f.name for f in msg.fields] == ["x", "y", "z", "index"] and msg.point_step == 16
        assert [(f.offset, f.datatype, f.count) for f in msg.fields] == [(0, 7, 1), (4, 7, 1), (8, 7, 1), (12, 5, 1)]
        assert msg.width == points.valid[i].sum() and msg.row_step == 16 * msg.width and msg.height == 1
        assert msg.header.frame_id == "a_frame_name_of_odd_length" and msg.header.stamp.nanosec == i
        if encoding == "ros1":
            assert msg.header.seq == 5 + i
        table = cloud_table(msg)
        np.testing.assert_array_equal(table[:, 3], np.flatnonzero(points.valid[i]))
        np.testing.assert_array_equal(table[:, 0], points.x[i][points.valid[i]])


def test_clouds_of_several_scan_topics(tmp_path, run_cli):
    from recordings import scans_from_batch, write_recording

    from scanbatch.simulate import simulate_scans

    scans = scans_from_batch(simulate_scans(5, beams=30, fov=3.0, seed=2))
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans, more_scans={"/scan2": scans})
    chain = tmp_path / "chain.yaml"
    chain.write_text(RANGE_CHAIN)
    result = run_cli(
        "filter", source, tmp_path / "a.mcap", "--chain", chain, "--cloud-topic", "/c", "--cloud-frame", "laser"
    )
    assert result.exit_code == 2 and "several scan topics" in result.stderr
    result = run_cli(
        "filter",
        source,
        tmp_path / "b.mcap",
        "--chain",
        chain,
        "--cloud-frame",
        "laser",
        "--cloud-topic",
        "/scan=/c1",
        "--cloud-topic",
        "/scan2=/c2",
    )
    assert result.exit_code == 0, result.output
    assert (
        len(read_clouds(tmp_path / "b.mcap", "mcap", "/c1"))
        == len(read_clouds(tmp_path / "b.mcap", "mcap", "/c2"))
        == 5
    )


def test_a_chain_without_transforms_does_not_load_scipy(tmp_path):
    from recordings import write_recording

    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", [Scan(ranges=[1.0, 2.0])])
    chain = tmp_path / "chain.yaml"
    chain.write_text(RANGE_CHAIN)
    code = (
        "import sys\nfrom scanbatch.cli import cli\n"
        f"try:\n    cli(['filter', {str(source)!r}, {str(tmp_path / 'o.mcap')!r}, '--chain', {str(chain)!r}, '-q'])\n"
        "except SystemExit as e:\n    assert not e.code, e.code\n"
        "assert 'scipy' not in sys.modules, 'scipy was imported'\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_replace_with_a_frame_aware_chain(tmp_path, run_cli):
    source, scans, _ = moving_recording(tmp_path / "in.bag", "rosbag1")
    chain = tmp_path / "chain.yaml"
    chain.write_text(BOX_CHAIN)
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, output, "--chain", chain, "--replace", "--quiet")
    assert result.exit_code == 0, result.output
    stored = sorted((m for m in read_back(output) if m.topic == "/scan"), key=lambda m: m.log_time)
    assert [m.log_time for m in stored] == [s.sec * S + s.nsec + 5_000_000 for s in scans]
    filtered = [decode_scan(m.data, "ros1") for m in stored]
    assert sum(int(np.isnan(f.ranges).sum()) for f in filtered) > sum(int(np.isnan(s.ranges).sum()) for s in scans)


EDGE_CHAINS = {
    "box": "- {name: f, type: laser_filters/LaserScanBoxFilter, params: {box_frame: base_link, min_x: 0.9, "
    "max_x: 1.45, min_y: -0.2, max_y: 0.2, min_z: -1.0, max_z: 1.0}}\n",
    "polygon": "- {name: f, type: laser_filters/LaserScanPolygonFilter, params: {polygon_frame: base_link, "
    "polygon: [[0.9, -0.2], [1.45, -0.2], [1.45, 0.2], [0.9, 0.2]]}}\n",
    "footprint": "- {name: f, type: laser_filters/LaserScanFootprintFilter, params: {inscribed_radius: 1.2}}\n",
}


@pytest.mark.parametrize("family", ["mcap", "rosbag1"])
@pytest.mark.parametrize("kind", sorted(EDGE_CHAINS))
def test_a_transform_logged_exactly_tf_wait_after_the_scan_is_waited_for(tmp_path, run_cli, family, kind):
    """/tf base_link -> laser sampled at 99 s and 101 s, scans at 100.0 and 100.5, everything logged at its stamp.

    The scan at 100.0 needs the 101 s sample, logged exactly --tf-wait (1 s) after it: waitForTransform checks
    once more at its deadline, so the scan is filtered with the transform interpolated at 100.0 (laser 1.0 m
    ahead); with a wait a hair shorter it fails, as the node's would.
    """
    encoding = "ros1" if family == "rosbag1" else "cdr"
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    messages = []
    for t, x in ((99, 0.0), (101, 2.0)):
        tf = stamped(store, "base_link", "laser", t * S, x, 0.0, 0.0, 0.0)
        messages.append(("/tf", TFM, t * S, store.types[TFM](transforms=[tf])))
    for sec, nsec in ((100, 0), (100, 500_000_000)):
        scan = Scan(ranges=[0.1, 0.3, 1.0], angle_min=0.0, angle_max=0.02, sec=sec, nsec=nsec, range_max=10.0)
        messages.append(("/scan", SCAN, sec * S + nsec, _scan_message(scan, store)))
    messages.sort(key=lambda m: m[2])
    source = tmp_path / ("in.bag" if family == "rosbag1" else "in.mcap")
    (_write_bag1(source, messages, "none") if family == "rosbag1" else _write_mcap(source, messages, encoding, 1024))
    chain = tmp_path / "chain.yaml"
    chain.write_text(EDGE_CHAINS[kind])
    output = tmp_path / output_name(family)
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["topics"][0]["scans_dropped"] == 0
    out = [decode_scan(m.data, encoding) for m in read_back(output) if m.topic == "/scan_filtered"]
    # at 100.0 the laser is 1.0 m ahead: beams at 1.1 and 1.3 m are inside (the footprint: 1.1 only); at 100.5
    # it is 1.5 m ahead and nothing is
    inside = [True, kind != "footprint", False]
    assert [bool(np.isnan(r)) for r in out[0].ranges] == inside
    assert not np.isnan(np.array(out[1].ranges)).any()
    result = run_cli(
        "filter", source, tmp_path / f"short_{output.name}", "--chain", chain, "--tf-wait", "0.999", "--json"
    )
    assert json.loads(result.stdout)["topics"][0]["scans_dropped"] == 1
