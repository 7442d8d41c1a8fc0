"""Chain files laid out as ROS users lay them out, read as ROS reads them: numbering, node names, --node."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from recordings import Scan, decode_scan, read_back, write_recording
from test_config import LASER_FILTERS

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError

RANGE = "laser_filters/LaserScanRangeFilter"


def ros2(*numbers: str, node: str = "scan_to_scan_filter_chain") -> str:
    """A ROS 2 chain of range filters under ``filter<number>`` keys, each named r<number>."""
    lines = [f"{node}:", "  ros__parameters:"]
    for number in numbers:
        lines += [f"    filter{number}:", f"      name: r{number}", f"      type: {RANGE}"]
    return "\n".join(lines) + "\n"


# -- ROS 2 numbering (item 1) ----------------------------------------------------------------------------


def test_ros2_stops_at_the_first_missing_number_and_says_which_filters_it_ignores():
    config = parse_chain(ros2("1", "3"), "c.yaml")  # a commented-out filter2
    assert [f.name for f in config.filters] == ["r1"]
    assert config.warnings == (
        "c.yaml:6: filter3 (r3) is ignored: ROS 2 reads filter1, filter2, ... up to the first missing number, "
        "here filter2",
    )


def test_ros2_runs_nothing_without_filter1():
    config = parse_chain(ros2("2", "10"), "c.yaml")
    assert config.filters == ()
    assert [w.split(": ", 1)[1] for w in config.warnings] == [
        "filter2 (r2) is ignored: ROS 2 reads filter1, filter2, ... up to the first missing number, here filter1",
        "filter10 (r10) is ignored: ROS 2 reads filter1, filter2, ... up to the first missing number, here filter1",
        "the chain holds no filter: every scan would be written unchanged",
    ]


def test_filter0_and_padded_numbers_are_not_read():
    config = parse_chain(ros2("0", "1", "02"), "c.yaml")
    assert [f.name for f in config.filters] == ["r1"]
    assert config.warnings == (
        "c.yaml:3: filter0 (r0) is ignored: ROS 2 numbers the filters from filter1",
        "c.yaml:9: filter02 (r02) is ignored: ROS 2 reads filter2, not filter02",
    )
    assert parse_chain(ros2("0"), "c.yaml").filters == ()


def test_numbers_order_the_chain_not_the_file():
    config = parse_chain(ros2("3", "1", "2"), "c.yaml")
    assert [f.name for f in config.filters] == ["r1", "r2", "r3"] and config.warnings == ()


def test_nested_chains_are_numbered_as_ros2_numbers_them():
    """laser_filters' own ros2 multiple_filters_example: its intensity_filter_chain holds only filter2."""
    median = "{name: median_5, type: filters/MultiChannelMedianFilterFloat, params: {number_of_observations: 5}}"
    text = (
        "scan_to_scan_filter_chain:\n  ros__parameters:\n    filter1:\n      type: laser_filters/LaserArrayFilter\n"
        "      name: laser_median_5\n      params:\n        range_filter_chain:\n          filter1:\n"
        f"            {median}\n        intensity_filter_chain:\n          filter2:\n            {median}\n"
    )
    chain = FilterChain(parse_chain(text, "c.yaml"))
    params = chain.filters[0].params
    assert len(params.range_filter_chain) == 1 and params.intensity_filter_chain == ()
    assert chain.warnings == [
        "c.yaml:10: filter 'laser_median_5': parameter 'intensity_filter_chain': line 11: filter2 (median_5) is "
        "ignored: ROS 2 reads filter1, filter2, ... up to the first missing number, here filter1"
    ]


def test_an_empty_chain_file_is_a_warning():
    for text in ("", "# nothing yet\n", "scan_filter_chain: []\n", "n:\n  ros__parameters: {}\n"):
        config = parse_chain(text, "c.yaml")
        assert config.filters == () and config.warnings == (
            "c.yaml: the chain holds no filter: every scan would be written unchanged",
        )
    assert parse_chain("- {name: r, type: laser_filters/LaserScanRangeFilter}", "c.yaml").warnings == ()


# -- where the chain sits (item 3) ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, node",
    [
        (ros2("1", "2"), "/scan_to_scan_filter_chain"),
        (ros2("1", "2", node="/robot1/scan_to_scan_filter_chain"), "/robot1/scan_to_scan_filter_chain"),
        (ros2("1", "2", node="/**"), "/**"),
        (
            "robot1:\n" + "".join("  " + line + "\n" for line in ros2("1", "2").splitlines()),
            "/robot1/scan_to_scan_filter_chain",
        ),
        (
            "fleet:\n  robot1:\n" + "".join("    " + line + "\n" for line in ros2("1", "2").splitlines()),
            "/fleet/robot1/scan_to_scan_filter_chain",
        ),
        (
            "/robot1:\n" + "".join("  " + line + "\n" for line in ros2("1", "2").splitlines()),
            "/robot1/scan_to_scan_filter_chain",
        ),
    ],
    ids=["node", "absolute", "wildcard", "nested", "nested twice", "absolute namespace"],
)
def test_every_ros2_layout_loads(text, node):
    config = parse_chain(text, "c.yaml")
    assert config.flavour == "ros2" and config.node == node and config.warnings == ()
    assert [f.name for f in config.filters] == ["r1", "r2"]


def test_dotted_parameter_names_are_nested_ones():
    text = (
        "laser_filter:\n  ros__parameters:\n    filter1.name: near\n"
        "    filter1.type: laser_filters/LaserScanRangeFilter\n    filter1.params.lower_threshold: 0.3\n"
        "    filter1.params:\n      upper_threshold: 4.0\n"
    )
    chain = FilterChain(parse_chain(text, "c.yaml"))
    assert chain.config.filters[0].name == "near"
    assert (chain.filters[0].params.lower_threshold, chain.filters[0].params.upper_threshold) == (0.3, 4.0)
    assert chain.config.filters[0].where("lower_threshold") == "c.yaml:5"


def test_a_wildcard_entry_and_a_node_entry_merge_as_ros2_merges_them():
    """A node takes every matching entry's parameters, the later overriding the earlier, one by one."""
    text = (
        "/**:\n  ros__parameters:\n    use_sim_time: true\n"
        "    filter1: {name: near, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 0.3}}\n"
        "front_filter:\n  ros__parameters:\n"
        "    filter1: {params: {upper_threshold: 4.0}}\n"
        "    filter2: {name: fill, type: laser_filters/InterpolationFilter}\n"
    )
    chain = FilterChain(parse_chain(text, "c.yaml"))
    assert chain.config.node == "/front_filter"
    assert [f.name for f in chain.config.filters] == ["near", "fill"]
    assert (chain.filters[0].params.lower_threshold, chain.filters[0].params.upper_threshold) == (0.3, 4.0)
    assert chain.config.filters[0].where("upper_threshold") == "c.yaml:7"


def test_several_nodes_need_node_and_the_error_names_them():
    text = (
        ros2("1", node="front_filter")
        + ros2("1", "2", node="rear_filter")
        + "/**:\n  ros__parameters: {use_sim_time: true}\n"
    )
    with pytest.raises(ScanbatchError) as err:
        parse_chain(text, "c.yaml")
    assert str(err.value) == "c.yaml: chains for several nodes (/front_filter, /rear_filter); choose one with --node"
    assert len(parse_chain(text, "c.yaml", node="front_filter").filters) == 1
    assert len(parse_chain(text, "c.yaml", node="/rear_filter").filters) == 2
    with pytest.raises(
        ScanbatchError,
        match=r"c.yaml: no entry for node side_filter \(it has '/front_filter', '/rear_filter', '/\*\*'\)",
    ):
        parse_chain(text, "c.yaml", node="side_filter")
    two = ros2("1", node="/robot1/laser_filter") + ros2("1", "2", node="/robot2/laser_filter")
    with pytest.raises(ScanbatchError) as err:
        parse_chain(two, "c.yaml", node="laser_filter")
    assert str(err.value) == (
        "c.yaml: --node laser_filter matches several nodes (/robot1/laser_filter, /robot2/laser_filter); "
        "choose one with --node"
    )
    assert len(parse_chain(two, "c.yaml", node="robot2/laser_filter").filters) == 2


def test_a_wildcard_chain_serves_any_node_name():
    config = parse_chain(ros2("1", node="/**"), "c.yaml", node="/robot1/laser_filter")
    assert config.node == "/robot1/laser_filter" and len(config.filters) == 1
    config = parse_chain(ros2("1", node="/robot1/*"), "c.yaml", node="/robot1/laser_filter")
    assert config.node == "/robot1/laser_filter"
    with pytest.raises(ScanbatchError, match="no entry for node /robot2/laser_filter"):
        parse_chain(ros2("1", node="/robot1/*"), "c.yaml", node="/robot2/laser_filter")


ROS1_CHAIN = "scan_filter_chain:\n- {name: near, type: laser_filters/LaserScanRangeFilter}\n"


@pytest.mark.parametrize(
    "text, node",
    [
        (ROS1_CHAIN, None),
        ("laser_filter:\n" + "".join("  " + line + "\n" for line in ROS1_CHAIN.splitlines()), "/laser_filter"),
        (
            "/robot1/laser_filter:\n" + "".join("  " + line + "\n" for line in ROS1_CHAIN.splitlines()),
            "/robot1/laser_filter",
        ),
        (
            "robot1:\n  laser_filter:\n" + "".join("    " + line + "\n" for line in ROS1_CHAIN.splitlines()),
            "/robot1/laser_filter",
        ),
    ],
    ids=["top", "under the node", "under its full name", "under namespace and node"],
)
def test_ros1_chains_nested_under_a_node_name_load(text, node):
    config = parse_chain(text, "c.yaml")
    assert config.flavour == "ros1" and config.node == node and [f.name for f in config.filters] == ["near"]


def test_ros1_chains_of_several_nodes_need_node():
    text = (
        "front_filter:\n  scan_filter_chain:\n  - {name: a, type: laser_filters/LaserScanRangeFilter}\n"
        "rear_filter:\n  scan_filter_chain:\n  - {name: b, type: laser_filters/LaserScanRangeFilter}\n"
    )
    with pytest.raises(ScanbatchError, match=r"^c.yaml: chains for several nodes \(/front_filter, /rear_filter\)"):
        parse_chain(text, "c.yaml")
    assert parse_chain(text, "c.yaml", node="rear_filter").filters[0].name == "b"
    with pytest.raises(ScanbatchError, match=r"no chain for node side_filter"):
        parse_chain(text, "c.yaml", node="side_filter")
    assert parse_chain(ROS1_CHAIN, "c.yaml", node="any_name").filters[0].name == "near"  # loaded in its namespace


def _laser_filters_ros2_test_chains() -> str:
    if not LASER_FILTERS.exists():
        return ""
    return subprocess.run(
        ["git", "-C", str(LASER_FILTERS), "show", "ros2:test/test_scan_filter_chain.yaml"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout


TEST_CHAINS = _laser_filters_ros2_test_chains()


@pytest.mark.skipif(not TEST_CHAINS, reason="laser_filters' repository is not fetched on this machine")
def test_laser_filters_own_test_file_of_several_nodes():
    """laser_filters' ros2 test/test_scan_filter_chain.yaml: one chain per test node, each chosen by --node."""
    with pytest.raises(ScanbatchError, match=r"chains for several nodes .*choose one with --node"):
        parse_chain(TEST_CHAINS, "t.yaml")
    for node, first in [
        ("shadow_filter_chain", "shadows"),
        ("mask_filter_chain", "mask"),
        ("interp_filter_chain", "interpolation"),
    ]:
        chain = FilterChain(parse_chain(TEST_CHAINS, "t.yaml", node=node))
        assert chain.config.node == f"/{node}" and chain.config.filters[0].name == first and not chain.warnings


# -- through the CLI ---------------------------------------------------------------------------------


def _scans(n: int = 3) -> list[Scan]:
    return [Scan(ranges=[0.1, 0.5, 1.0, 5.0], sec=100 + k) for k in range(n)]


def test_cli_runs_only_what_ros2_reads_warns_and_strict_refuses(tmp_path, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    chain = tmp_path / "c.yaml"
    chain.write_text(
        "scan_to_scan_filter_chain:\n  ros__parameters:\n"
        "    filter1: {name: near, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 0.3}}\n"
        "    # filter2: {name: far, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 2.0}}\n"
        "    filter3: {name: far, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 2.0}}\n"
    )
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    warning = (
        f"{chain}:5: filter3 (far) is ignored: ROS 2 reads filter1, filter2, ... up to the first missing number, "
        "here filter2"
    )
    assert "warning" not in result.stderr  # with --json, warnings are inside the document
    summary = json.loads(result.stdout)
    assert summary["warnings"] == [warning]
    plain = run_cli("filter", source, tmp_path / "plain.mcap", "--chain", chain, "-q")
    assert plain.stderr == f"scanbatch: warning: {warning}\n"
    assert [f["name"] for f in summary["topics"][0]["filters"]] == ["near"]
    out = [m for m in read_back(tmp_path / "out.mcap") if m.topic == "/scan_filtered"]
    assert len(out) == 3
    assert np.isnan(decode_scan(out[0].data, "cdr").ranges[0]) and decode_scan(out[0].data, "cdr").ranges[3] == 5.0
    strict = run_cli("filter", source, tmp_path / "strict.mcap", "--chain", chain, "--strict")
    assert strict.exit_code == 2 and not (tmp_path / "strict.mcap").exists()
    assert strict.stderr == f"scanbatch: error: {warning} (refused: --strict)\n"
    checked = run_cli("check", chain)
    assert checked.exit_code == 0 and f"scanbatch: warning: {warning}\n" == checked.stderr
    assert "ok, 1 filters, read as ros2, node /scan_to_scan_filter_chain" in checked.stdout
    assert run_cli("check", chain, "--strict").exit_code == 2


def test_cli_empty_chain_warns(tmp_path, run_cli):
    chain = tmp_path / "empty.yaml"
    chain.write_text("# filters to come\n")
    checked = run_cli("check", chain)
    assert checked.exit_code == 0 and checked.stdout == f"{chain}: ok, 0 filters, read as ros1\n"
    assert (
        checked.stderr
        == f"scanbatch: warning: {chain}: the chain holds no filter: every scan would be written unchanged\n"
    )
    assert run_cli("check", chain, "--strict").exit_code == 2


def test_cli_node_per_topic_reads_two_nodes_of_one_file(tmp_path, run_cli):
    """One file with a front and a rear laser's filter nodes: --node TOPIC=NODE gives each topic its own."""
    source = write_recording(
        tmp_path / "in.bag", "rosbag1", "none", _scans(), topic="/front", more_scans={"/rear": _scans()}
    )
    chain = tmp_path / "lasers.yaml"
    chain.write_text(
        "front_filter:\n  ros__parameters:\n"
        "    filter1: {name: near, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 0.3}}\n"
        "rear_filter:\n  ros__parameters:\n"
        "    filter1: {name: far, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 2.0}}\n"
    )
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 2 and "choose one with --node" in result.stderr
    result = run_cli(
        "filter",
        source,
        output,
        "--chain",
        chain,
        "--node",
        "/front=front_filter",
        "--node",
        "/rear=rear_filter",
        "--json",
    )
    assert result.exit_code == 0, result.output
    topics = {t["topic"]: [f["name"] for f in t["filters"]] for t in json.loads(result.stdout)["topics"]}
    assert topics == {"/front": ["near"], "/rear": ["far"]}
    result = run_cli("filter", source, tmp_path / "x.bag", "--chain", chain, "--node", "=front_filter")
    assert result.exit_code == 2 and "--node '=front_filter': write NODE or TOPIC=NODE" in result.stderr


def test_ros1_chains_under_keys_of_their_own_are_chosen_with_node():
    """laser_filters' Noetic test file: one chain per key, each configured by its own name."""
    text = (
        "intensity_filter_chain:\n- {name: i, type: laser_filters/LaserScanIntensityFilter}\n"
        "interp_filter_chain:\n- {name: interpolation, type: laser_filters/InterpolationFilter}\n"
    )
    with pytest.raises(ScanbatchError, match=r"cannot tell which key holds the chain .*choose one with --node"):
        parse_chain(text, "c.yaml")
    assert parse_chain(text, "c.yaml", node="interp_filter_chain").filters[0].name == "interpolation"
    only = parse_chain("only_chain:\n- {name: i, type: laser_filters/InterpolationFilter}\n", "c.yaml", node="x")
    assert only.filters[0].name == "i" and only.node is None  # under no node name: any node's


def test_cli_plot_says_which_filters_ros2_ignores(tmp_path, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    chain = tmp_path / "c.yaml"
    chain.write_text(ros2("1", "3"))
    result = run_cli("plot", source, "--chain", chain, "-o", tmp_path / "a.png")
    assert result.exit_code == 0, result.output
    assert result.stderr.startswith(f"scanbatch: warning: {chain}:6: filter3 (r3) is ignored: ROS 2 reads filter1")
    assert "  r1 [LaserScanRangeFilter]" in result.stdout and "r3" not in result.stdout
