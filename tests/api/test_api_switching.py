"""Filters that switch on and off, from Python: ``filter_recording(active=..., replay_params=...)``,
``load_chain(active=...)``, and ``Chain.follow(recording)`` before ``Chain.apply``, on the docking example
(a box filter on while /docking/active is true), against the command line's output and a plain computation
of which scans the box saw."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from recordings import decode_scan, read_back

import scanbatch
from scanbatch.errors import ScanbatchError

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "docking"
DOCKING = EXAMPLE / "docking.mcap"
CHAIN = EXAMPLE / "chain.yaml"


def _docking():
    spec = importlib.util.spec_from_file_location("make_docking", EXAMPLE / "make_docking.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _scans(path: Path, topic: str) -> np.ndarray:
    messages = sorted((m for m in read_back(path) if m.topic == topic), key=lambda m: m.log_time)
    return np.array([decode_scan(m.data, "cdr").ranges for m in messages], np.float32)


def _docked(t: np.ndarray) -> np.ndarray:
    """Plain: /docking/active at each scan (the message at a change is logged 2 µs after that instant's scan)."""
    begin, end = _docking().DOCKING
    return (t > begin) & (t <= end)


T = np.arange(400) / 20.0  # the scans' times after the first message


@pytest.mark.parametrize("batch_size", [7, 1000])
def test_a_chain_that_follows_the_recording_applies_as_the_command_line_filters(tmp_path, run_cli, batch_size):
    output = tmp_path / "out.mcap"
    assert run_cli("filter", DOCKING, output, "--chain", CHAIN).exit_code == 0
    chain = scanbatch.load_chain(CHAIN)
    assert chain.switched
    with scanbatch.open(DOCKING) as recording:
        first = next(recording.scans("/scan", batch_size=batch_size))
        with pytest.raises(ScanbatchError, match=r"chain\.follow\(recording\)"):
            chain.apply(first)
        assert chain.follow(recording) == []
        transforms = recording.transforms()
        got = [chain.apply(batch, transforms).batch.ranges for batch in recording.scans("/scan", batch_size)]
    assert np.concatenate(got).view(np.uint32).tolist() == _scans(output, "/scan_filtered").view(np.uint32).tolist()
    (box,) = chain.stats
    assert (box.scans, box.scans_inactive) == (_docked(T).sum(), (~_docked(T)).sum())
    with pytest.raises(ScanbatchError, match="follows a recording already"):
        chain.follow(scanbatch.open(DOCKING))


def test_a_condition_topic_the_recording_lacks_is_refused_by_follow():
    chain = scanbatch.load_chain(CHAIN.read_text().replace("/docking/active", "/docking/activ"))
    with scanbatch.open(DOCKING) as recording, pytest.raises(ScanbatchError) as refused:
        chain.follow(recording)
    assert "topic /docking/activ is not in the recording; did you mean /docking/active?" in str(refused.value)


def test_filter_recording_takes_windows_as_active_does(tmp_path, run_cli):
    """A window and the condition together: the box runs from 10 s on while docking (both must hold)."""
    output = tmp_path / "api.mcap"
    summary = scanbatch.filter_recording(DOCKING, output, CHAIN, active={"dock_box": "10:"}, batch_size=7)
    on = _docked(T) & (T >= 10)
    (box,) = summary.topics[0].filters
    assert (box.scans, box.scans_inactive) == (on.sum(), (~on).sum()) == (81, 319)
    raw, out = _scans(output, "/scan"), _scans(output, "/scan_filtered")
    assert (out[~on].view(np.uint32) == raw[~on].view(np.uint32)).all()
    assert np.isnan(out[on]).sum() > np.isnan(raw[on]).sum()
    cli = tmp_path / "cli.mcap"
    result = run_cli("filter", DOCKING, cli, "--chain", CHAIN, "--active", "dock_box=10:", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["topics"][0]["filters"][0]["scans_inactive"] == 319
    assert _scans(cli, "/scan_filtered").view(np.uint32).tolist() == out.view(np.uint32).tolist()
    chain = scanbatch.load_chain(CHAIN, active={"dock_box": ["10:12", "13:"]})
    assert [w.text() for w in chain.config.switches["dock_box"].windows] == ["[10 s, 12 s)", "[13 s, end)"]
    with pytest.raises(ScanbatchError, match="--active dock_bx: no filter of that name in the chain; did you mean"):
        scanbatch.filter_recording(DOCKING, tmp_path / "x.mcap", CHAIN, active={"dock_bx": "1:2"})
    with pytest.raises(ScanbatchError, match="--active dock_box=2:1: the window ends before it begins"):
        scanbatch.load_chain(CHAIN, active={"dock_box": "2:1"})
    assert not (tmp_path / "x.mcap").exists()
