"""ScanBatch helpers: grouping scans by frame_id."""

from __future__ import annotations

import numpy as np

from scanbatch.scan import ScanBatch


def batch_of(frames: list[str]) -> ScanBatch:
    batch = ScanBatch.empty(len(frames), 3, 0)
    batch.frame_id[:] = frames
    return batch


def plain_groups(frames: list[str]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i, frame in enumerate(frames):
        out.setdefault(frame, []).append(i)
    return out


def test_one_frame_is_one_group_of_every_row():
    groups = batch_of(["laser"] * 5).frame_groups()
    assert len(groups) == 1 and groups[0][0] == "laser" and groups[0][1].tolist() == [0, 1, 2, 3, 4]


def test_mixed_frames_match_a_plain_loop():
    rng = np.random.default_rng(0)
    for n in (2, 7, 300):
        frames = [str(f) for f in rng.choice(["laser", "rear", "", "/top", "a b"], n)]
        groups = batch_of(frames).frame_groups()
        assert [f for f, _ in groups] == sorted(set(frames))
        assert {f: rows.tolist() for f, rows in groups} == plain_groups(frames)
        assert all(rows.dtype.kind == "i" for _, rows in groups)


def test_empty_batch_and_a_selection():
    assert batch_of([]).frame_groups() == []
    picked = batch_of(["a", "b", "a", "c"]).select(np.array([True, False, True, False]))
    assert [(f, rows.tolist()) for f, rows in picked.frame_groups()] == [("a", [0, 1])]
