"""Chain YAML as laser_filters users write it, and the errors for everything else."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import load_chain, parse_chain
from scanbatch.errors import ScanbatchError
from scanbatch.filters.registry import build_filter

CHAINS = Path(__file__).parent / "chains"
LASER_FILTERS = Path("/work/.mirror/ros-perception+laser_filters/repo")


def test_ros1_list():
    config = load_chain(CHAINS / "ros1_list.yaml")
    assert config.flavour == "ros1"
    assert [(f.name, f.type) for f in config.filters] == [
        ("near", "laser_filters/LaserScanRangeFilter"),
        ("shiny", "laser_filters/LaserScanIntensityFilter"),
    ]
    assert config.filters[0].params == {"lower_threshold": 0.3, "upper_threshold": 8.0}
    assert config.filters[0].line == 3


def test_null_params_other_key_bare_list_and_empty_file():
    assert load_chain(CHAINS / "ros1_null_params.yaml").filters[0].params == {}
    other = load_chain(CHAINS / "ros1_other_key.yaml")
    assert [f.name for f in other.filters] == ["range"]
    assert load_chain(CHAINS / "ros1_bare_list.yaml").filters[0].params == {"lower_threshold": 0.2}
    empty = load_chain(CHAINS / "empty.yaml")
    assert empty.filters == ()
    assert FilterChain(empty).stages == []


def test_ros2_numbered_filters_in_numeric_order_with_ros2_defaults():
    config = load_chain(CHAINS / "ros2_numbered.yaml")
    assert config.flavour == "ros2"
    assert [f.name for f in config.filters] == ["first", "second", "last"]
    last = build_filter(config.filters[2], config.flavour)
    assert math.isnan(last.params.lower_replacement_value)  # ROS 2 defaults to NaN
    first = build_filter(config.filters[0], config.flavour)
    assert first.params.lower_replacement_value == -math.inf
    ros1 = build_filter(config.filters[2], "ros1")
    assert ros1.params.lower_replacement_value == 0.0  # Noetic's RangeFilter.cfg default


def test_ros2_only_parameter_accepted_in_ros1_chain():
    chain = FilterChain(load_chain(CHAINS / "ros1_ros2_param.yaml"))
    assert chain.stages[0][0].params.disp_histogram == 0


def test_noetic_only_parameter_refused_in_ros2_chain():
    text = """
node:
  ros__parameters:
    filter1:
      name: i
      type: laser_filters/LaserScanIntensityFilter
      params: {invert: true}
"""
    with pytest.raises(ScanbatchError, match=r"x.yaml:7: .*'invert' exists only in the ROS1 \(Noetic\)"):
        FilterChain(parse_chain(text, "x.yaml"))
    assert FilterChain(parse_chain(text, "x.yaml", flavour="ros1")).stages[0][0].params.invert is True


def test_enabled_false_keeps_the_filter_out_of_the_run():
    chain = FilterChain(load_chain(CHAINS / "disabled.yaml"))
    assert [s.name for s in chain.stats] == ["range", "dark"]
    assert [stats.name for _, stats in chain.stages] == ["range"]
    assert FilterChain(load_chain(CHAINS / "disabled.yaml"), disabled=["range"]).stages == []


def test_scientific_notation_is_a_number():
    config = parse_chain("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 1e-3}}", "c")
    assert build_filter(config.filters[0], "ros1").params.lower_threshold == 0.001


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "- {name: r, type: laser_filters/LaserScanRangeFiltr}",
            r"c.yaml:1: .*unknown type .*did you mean 'laser_filters/LaserScanRangeFilter'",
        ),
        ("- {name: r, type: laser_filters/RangeFilter}", r"did you mean 'laser_filters/LaserScanRangeFilter'"),
        (
            "- {name: r, type: laser_filters/LaserScanRangeFilter, params: {lower_treshold: 1}}",
            r"no parameter 'lower_treshold'; did you mean 'lower_threshold'",
        ),
        (
            "- {name: r, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: fast}}",
            r"'lower_threshold' must be a number, not 'fast'",
        ),
        (
            "- {name: r, type: laser_filters/LaserScanRangeFilter, params: {use_message_range_limits: 1}}",
            r"must be true or false, not 1",
        ),
        (
            "- {name: r, type: laser_filters/LaserScanIntensityFilter, params: {disp_histogram: 1.0}}",
            r"must be an integer, not 1.0 \(write 1\)",
        ),
        ("- {name: r}", r"c.yaml:1: every filter needs a type"),
        ("- {type: laser_filters/LaserScanRangeFilter}", r"every filter needs a name"),
        ("- {name: r, type: laser_filters/LaserScanRangeFilter, parms: {}}", r"unexpected key 'parms'"),
        ("- {name: r, type: laser_filters/LaserScanRangeFilter, params: [1]}", r"params of r must be a mapping"),
        ("- {name: r, type: laser_filters/LaserScanRangeFilter, enabled: no-thanks}", r"enabled must be true or false"),
        ("scan_filter_chain:\n- name: r\n  type: [oops\n", r"c.yaml:\d+:\d+: YAML syntax error"),
        ("a: 1\na: 2\n", r"c.yaml:2: duplicate key 'a'"),
        ("chain_a: []\nchain_b: []\n", r"cannot tell which key holds the chain"),
        ("42", r"a chain file holds a mapping or a list"),
        (
            "n:\n  ros__parameters:\n    filtr1: {name: a, type: laser_filters/LaserScanRangeFilter}\n",
            r"c.yaml:3: unexpected key 'filtr1'",
        ),
    ],
)
def test_errors_name_file_line_filter_and_parameter(text, message):
    with pytest.raises(ScanbatchError, match=message):
        FilterChain(parse_chain(text, "c.yaml"))


def test_missing_and_unreadable_chain_files(tmp_path):
    with pytest.raises(ScanbatchError, match="chain file not found"):
        load_chain(tmp_path / "nope.yaml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScanbatchError, match="cannot read chain file"):
        load_chain(tmp_path / "bin.yaml")


def _laser_filters_examples() -> list[tuple[str, str]]:
    if not LASER_FILTERS.exists():
        return []
    out = []
    for branch in ("noetic-devel", "ros2"):
        names = subprocess.run(
            ["git", "-C", str(LASER_FILTERS), "ls-tree", "--name-only", branch, "examples/"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        for name in names:
            if name.endswith(".yaml"):
                text = subprocess.run(
                    ["git", "-C", str(LASER_FILTERS), "show", f"{branch}:{name}"],
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
                out.append((f"{branch}:{name}", text))
    return out


EXAMPLES = _laser_filters_examples()


@pytest.mark.skipif(not EXAMPLES, reason="laser_filters' repository is not fetched on this machine")
@pytest.mark.parametrize("where, text", EXAMPLES, ids=[w for w, _ in EXAMPLES])
def test_laser_filters_own_examples_load(where, text):
    """Each example of laser_filters (both branches) parses; those whose filters exist also configure."""
    config = parse_chain(text, where)
    if where.endswith("point_cloud_footprint_filter_example.yaml"):  # a PointCloud filter chain, not a scan one
        assert [f.type for f in config.filters] == ["laser_filters/PointCloudFootprintFilter"]
        return
    FilterChain(config)


def test_ros2_nodes_without_filters_duplicate_names_and_huge_numbers():
    two_nodes = "a:\n  ros__parameters: {x: 1}\nb:\n  ros__parameters: {y: 2}\n"
    with pytest.raises(ScanbatchError, match=r"c.yaml: no node's ros__parameters holds filter1"):
        parse_chain(two_nodes, "c.yaml")
    duplicate = (
        "- {name: a, type: laser_filters/LaserScanRangeFilter}\n- {name: a, type: laser_filters/InterpolationFilter}\n"
    )
    with pytest.raises(ScanbatchError, match=r"c.yaml:2: a filter named 'a' already exists in the chain \(line 1\)"):
        parse_chain(duplicate, "c.yaml")
    huge = "- {name: a, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: " + "9" * 400 + "}}\n"
    with pytest.raises(ScanbatchError, match=r"'lower_threshold' is too large"):
        FilterChain(parse_chain(huge, "c.yaml"))


def test_ros2_refuses_an_integer_for_a_double_parameter_as_rclcpp_does(tmp_path, run_cli):
    """ROS 2's FilterBase declares lower_threshold a double: an integer override makes the node fail to configure."""
    ros2 = (
        "scan_to_scan_filter_chain:\n  ros__parameters:\n    filter1:\n      name: intensity\n"
        "      type: laser_filters/LaserScanIntensityFilter\n      params: {lower_threshold: 8000, disp_histogram: 0}\n"
    )
    chain = tmp_path / "ros2.yaml"
    chain.write_text(ros2)
    result = run_cli("check", chain)
    assert result.exit_code == 2
    assert result.stderr == (
        f"scanbatch: error: {chain}:6: filter 'intensity': parameter 'lower_threshold' must be a double in a ROS 2 "
        "chain, not the integer 8000 (write 8000.0: ROS 2 declares it a double and its node fails to configure on "
        "an integer)\n"
    )
    chain.write_text(ros2.replace("8000,", "8000.0,"))
    assert run_cli("check", chain).exit_code == 0
    ros1 = tmp_path / "ros1.yaml"  # ROS1's getParam(double) takes an XmlRpc int
    ros1.write_text(
        "- {name: intensity, type: laser_filters/LaserScanIntensityFilter, params: {lower_threshold: 8000}}"
    )
    result = run_cli("check", ros1)
    assert result.exit_code == 0 and "lower_threshold: 8000.0\n" in result.stdout
    optional = "- {name: a, type: laser_filters/LaserScanAngularBoundsFilterInPlace, params: {lower_angle: -1, "
    optional += "upper_angle: 1.0}}"
    with pytest.raises(ScanbatchError, match=r"'lower_angle' must be a double in a ROS 2 chain, not the integer -1"):
        FilterChain(parse_chain(optional, "c.yaml", flavour="ros2"))
    assert FilterChain(parse_chain(optional, "c.yaml")).filters[0].params.lower_angle == -1.0
