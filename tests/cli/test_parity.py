"""Every C++ parity vector in tests/data/parity, through the real CLI, on MCAP (cdr) and ROS1 bag inputs."""

from __future__ import annotations

import pytest
from conftest import PARITY
from parity import build_input, compare_scan, expected_outputs, load_cases, output_scans
from recordings import output_name

from scanbatch.filters.registry import registered

CASES = load_cases(PARITY)
# Documented departures (see tests/data/parity/README.md): tested in test_speckle.py and below.
DEPARTURES = {"range_bool_as_int_param"} | {c["name"] for c in CASES if c["name"].startswith("speckle_type1_")}
KNOWN = registered()
RUNNABLE = [c for c in CASES if c["name"] not in DEPARTURES and all(t in KNOWN for t in c["filter_types"])]
INPUTS = [("mcap", "cdr"), ("rosbag1", "none")]


def _chain(case: dict, tmp_path):
    chain = tmp_path / "chain.yaml"
    chain.write_text(case["chain_yaml"])
    return chain


@pytest.mark.parametrize("family,detail", INPUTS)
@pytest.mark.parametrize("case", RUNNABLE, ids=lambda c: c["name"])
def test_parity_case(case, family, detail, tmp_path, run_cli):
    source = build_input(case, tmp_path / output_name(family, "in"), family, detail)
    output = tmp_path / output_name(family, "out")
    result = run_cli("filter", source, output, "--chain", _chain(case, tmp_path), "--quiet")
    if not case["configure_ok"]:
        assert result.exit_code == 2, result.output
        assert not output.exists()
        message = result.stderr.strip()
        assert message.count("\n") == 0 and "error" in message
        assert any(spec_name in message for spec_name in _filter_names(case)), message
        return
    assert result.exit_code == 0, result.output
    got = output_scans(output, family, detail)
    want = expected_outputs(case)
    assert len(got) == len(want), f"{len(got)} output scans, the C++ published {len(want)}"
    ok_log_times = [10**9 + i * 10**6 for i, o in enumerate(case["outputs"]) if o["ok"]]
    assert [t for t, _ in got] == ok_log_times
    problems = [p for k, ((_, scan), exp) in enumerate(zip(got, want)) for p in compare_scan(exp, scan, f"output {k}")]
    assert not problems, "\n".join(problems[:10])


def _filter_names(case: dict) -> list[str]:
    import yaml

    chain = yaml.safe_load(case["chain_yaml"])
    return [f["name"] for f in next(iter(chain.values()))]


def test_bool_given_as_int_is_refused(tmp_path, run_cli):
    """range_bool_as_int_param: the C++ silently ignores `use_message_range_limits: 1`; we refuse it."""
    case = next(c for c in CASES if c["name"] == "range_bool_as_int_param")
    source = build_input(case, tmp_path / "in.mcap", "mcap", "cdr")
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", _chain(case, tmp_path))
    assert result.exit_code == 2
    assert "use_message_range_limits" in result.stderr and "true or false" in result.stderr
    assert not (tmp_path / "out.mcap").exists()


def test_parity_vectors_present():
    """The vectors travel with the repository (tests/data/parity), so every clone tests parity."""
    assert len(CASES) >= 60


def test_every_parity_case_is_run():
    """No case is left out for want of a filter: each runs above or is a documented departure."""
    assert {c["name"] for c in CASES} == {c["name"] for c in RUNNABLE} | DEPARTURES
