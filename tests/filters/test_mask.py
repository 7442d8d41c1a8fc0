"""LaserScanMaskFilter against a transcription of the C++ loop, its parameter checks and its extensions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import chain_yaml, configure, make_batch, run, run_cli_chain, same_bits
from recordings import Scan

from scanbatch.errors import ScanbatchError

MASK = "laser_filters/LaserScanMaskFilter"


def reference(ranges: list[float], frame: str, masks: dict[str, list[int]], value: float = math.nan) -> list[float]:
    """The C++ update(), with its guard fixed: an index is used only when 0 <= index < len."""
    out = [np.float32(r) for r in ranges]
    if frame not in masks:
        return out
    for index in masks[frame]:
        if index >= len(out) or index < 0:  # C++: `if (*it > len) continue;` on size_t (negatives wrap)
            continue
        out[index] = np.float32(value)
    return out


def test_masks_listed_indices_of_matching_frames_only():
    filt = configure(MASK, {"masks": {"laser": [0, 2], "rear": [1]}})
    batch = make_batch([[1, 2, 3, 4], [1, 2, 3, 4], [1, 2, 3, 4]], frame_id=["laser", "rear", "other"])
    nan = math.nan
    assert same_bits(run(filt, batch), [[nan, 2, nan, 4], [1, nan, 3, 4], [1, 2, 3, 4]])


def test_index_equal_to_size_and_negative_indices_are_ignored():
    """The C++ writes one past the end for index == size (its guard is `> len`); we ignore it."""
    filt = configure(MASK, {"masks": {"laser": [-1, -5, 3, 4, 99, 1]}})
    out = run(filt, make_batch([[1, 2, 3, 4]]))
    assert same_bits(out, [[1, math.nan, 3, math.nan]])
    assert same_bits(run(filt, make_batch([[1, 2, 3]])), [[1, math.nan, 3]])  # 3 == size: ignored


def test_random_scans_match_the_reference():
    rng = np.random.default_rng(3)
    masks = {"laser": [*sorted(rng.choice(60, 12, replace=False).tolist()), 60, 61, -2], "b": [0, 59]}
    filt = configure(MASK, {"masks": masks})
    for beams in (1, 2, 59, 60, 61, 200):
        ranges = rng.choice([0.5, 3.0, np.nan, np.inf, -np.inf, -1.0, 0.0], size=(5, beams)).astype(np.float32)
        frames = ["laser", "b", "c", "laser", "b"]
        out = run(filt, make_batch(ranges, frame_id=frames))
        want = [reference(ranges[i].tolist(), frames[i], masks) for i in range(5)]
        assert same_bits(out, want), beams


def test_empty_scans_and_batches():
    filt = configure(MASK, {"masks": {"laser": [0, 1]}})
    assert run(filt, make_batch(np.zeros((3, 0)))).shape == (3, 0)
    assert run(filt, make_batch(np.zeros((0, 4)))).shape == (0, 4)


def test_empty_mask_and_unknown_frame_pass_unchanged():
    filt = configure(MASK, {"masks": {"laser": [], "other": [0]}})
    batch = make_batch([[1, 2], [3, 4]], frame_id=["laser", "nobody"])
    assert same_bits(run(filt, batch), [[1, 2], [3, 4]])


def test_ranges_of_indices_extension():
    filt = configure(MASK, {"masks": {"laser": [[2, 4], 7, [9, 100], [-3, 0]]}})
    out = run(filt, make_batch([np.arange(1, 12)]))
    want = np.arange(1, 12, dtype=np.float32)
    want[[0, 2, 3, 4, 7, 9, 10]] = np.nan
    assert same_bits(out, [want])
    # the same beams as the expanded list through the reference
    expanded = [0, 2, 3, 4, 7, *range(9, 101)]
    assert same_bits(out, [reference(list(np.arange(1, 12)), "laser", {"laser": expanded})])


def test_replacement_value_extension():
    filt = configure(MASK, {"masks": {"laser": [1]}, "replacement_value": -1.5})
    assert same_bits(run(filt, make_batch([[1, 2, 3]])), [[1, -1.5, 3]])
    filt = configure(MASK, {"masks": {"laser": [0]}, "replacement_value": float("inf")})
    assert same_bits(run(filt, make_batch([[1, 2]])), [[np.inf, 2]])


def test_beam_count_changes_between_batches():
    filt = configure(MASK, {"masks": {"laser": [[1, 5]]}})
    assert same_bits(run(filt, make_batch([[1, 1, 1]])), [[1, math.nan, math.nan]])
    assert same_bits(run(filt, make_batch([[1] * 7])), [[1, *[math.nan] * 5, 1]])


@pytest.mark.parametrize(
    "masks, message",
    [
        ([0, 1, 2], "must map each frame_id"),
        ({"laser": [1.0]}, "Noetic reads mask indices as integers (write 1)"),
        ({"laser": [True]}, "an index is a number"),
        ({"laser": ["3"]}, "an index is a number"),
        ({"laser": 3}, "must be a list of beam indices"),
        ({"laser": {"a": 1}}, "must be a list of beam indices"),
        ({"laser": [[1, 2, 3]]}, "a range of indices is [first, last]"),
        ({"laser": [[5, 2]]}, "first index is after its last"),
        ({1: [0]}, "frame ids are strings"),
    ],
)
def test_noetic_refuses_bad_masks(masks, message):
    with pytest.raises(ScanbatchError, match="parameter 'masks'") as err:
        configure(MASK, {"masks": masks})
    assert message in str(err.value)


def test_masks_is_required_and_noetic_accepts_an_empty_map():
    with pytest.raises(ScanbatchError, match="needs parameter 'masks'"):
        configure(MASK, {})
    with pytest.raises(ScanbatchError, match="needs parameter 'masks'"):
        configure(MASK, {}, "ros2")
    assert configure(MASK, {"masks": {}}).params.masks == {}


def test_ros2_reads_numbers_truncated_to_int():
    """ROS 2 reads masks.<frame> as doubles and static_casts them to int (toward zero)."""
    filt = configure(MASK, {"masks": {"laser": [1.0, 2.9, -0.5, -1.0, 4.0, [5.5, 6]]}}, "ros2")
    assert filt.params.masks["laser"] == ((1, 1), (2, 2), (0, 0), (-1, -1), (4, 4), (5, 6))
    out = run(filt, make_batch([[1, 2, 3, 4, 5, 6, 7, 8]]))
    assert same_bits(out, [[math.nan, math.nan, math.nan, 4, math.nan, math.nan, math.nan, 8]])


@pytest.mark.parametrize(
    "masks, message",
    [
        ({}, "fails to configure without a mask"),
        ([1.0], "must map each frame_id"),
        ({"a": [math.nan]}, "finite"),
        ({"laser": [100, 101]}, "holds the integer 100: ROS 2 reads mask indices as doubles (write 100.0"),
    ],
)
def test_ros2_refuses(masks, message):
    with pytest.raises(ScanbatchError, match="parameter 'masks'") as err:
        configure(MASK, {"masks": masks}, "ros2")
    assert message in str(err.value)


def test_cli_masks_two_frames_ros2_layout(run_cli, tmp_path):
    chain = chain_yaml(MASK, {"masks": {"laser": [0.0, 3.0], "rear": [[1.0, 2.0]]}}, "ros2", name="mask")
    scans = [Scan([1.0, 2.0, 3.0, 4.0], frame_id="laser"), Scan([1.0, 2.0, 3.0, 4.0], frame_id="rear")]
    result, out = run_cli_chain(run_cli, tmp_path, chain, scans, "rosbag1")
    assert result.exit_code == 0, result.output
    assert same_bits([list(m.ranges) for m in out], [[math.nan, 2, 3, math.nan], [1, math.nan, math.nan, 4]])


def test_cli_refuses_a_list_of_masks(run_cli, tmp_path):
    chain = chain_yaml(MASK, {"masks": [0, 1]}, name="mask")
    result, _ = run_cli_chain(run_cli, tmp_path, chain, [Scan([1.0])])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "'mask'" in result.stderr and "masks" in result.stderr
    assert not (tmp_path / "out.mcap").exists()
