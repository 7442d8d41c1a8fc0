"""The chain file's ``active`` and ``when`` keys, ``--active NAME=FROM:TO``, and how ``scanbatch check`` shows them."""

from __future__ import annotations

import warnings

import pytest
import yaml

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import check_active, parse_chain, with_active
from scanbatch.chain.effective import chain_parameters, parameters_text
from scanbatch.chain.switches import (
    END_OF_TIME,
    Bound,
    Window,
    parse_active_options,
)
from scanbatch.errors import ScanbatchError

RANGE = "laser_filters/LaserScanRangeFilter"


def ros1(**extra) -> str:
    entry = {"name": "r", "type": RANGE, "params": {"lower_threshold": 0.5}, **extra}
    return yaml.safe_dump({"scan_filter_chain": [entry]}, sort_keys=False)


def ros2(**extra) -> str:
    entry = {"name": "r", "type": RANGE, "params": {"lower_threshold": 0.5}, **extra}
    return yaml.safe_dump({"scan_to_scan_filter_chain": {"ros__parameters": {"filter1": entry}}}, sort_keys=False)


def switch(text: str):
    config = parse_chain(text, "chain.yaml")
    return config.switches.get("r"), config


def test_the_issues_example_in_both_layouts() -> None:
    active = [{"from": 12.5, "to": 40.0}, {"from_time": 1700000012.5, "to_time": 1700000040.0}]
    when = {"topic": "/docking/active", "equals": True}
    for text in (ros1(active=active, when=when), ros2(active=["12.5:40.0"], when=when)):
        found, _config = switch(text)
        assert found.windows[0] == Window(Bound(12_500_000_000), Bound(40_000_000_000))
        assert found.condition.topic == "/docking/active"
        assert found.condition.path == ("data",) and not found.condition.field_given
        assert found.condition.test.kind == "equals" and found.condition.test.values == (True,)
    found, _ = switch(ros1(active=active))
    assert found.windows[1] == Window(Bound(1_700_000_012_500_000_000, True), Bound(1_700_000_040_000_000_000, True))
    assert found.condition is None


def test_ros2_dotted_keys_and_nested_when() -> None:
    text = """
scan_to_scan_filter_chain:
  ros__parameters:
    filter1:
      name: r
      type: laser_filters/LaserScanRangeFilter
      active: ["1:2"]
      when.topic: /mode
      when.field: mode.name
      when.in: [docking, charging]
      params: {lower_threshold: 0.5}
"""
    found, config = switch(text)
    assert config.flavour == "ros2" and not config.warnings
    assert found.condition.path == ("mode", "name") and found.condition.field_given
    assert found.condition.test.values == ("docking", "charging")


def test_windows_in_every_form() -> None:
    found, _ = switch(ros1(active={"from": 3}))  # one window as a mapping; no end: until the end
    assert found.windows == (Window(Bound(3_000_000_000)),)
    assert found.windows[0].span(100) == (3_000_000_100, END_OF_TIME)
    found, _ = switch(ros1(active=[{"to": 2.5}, "7:", ":1", "0.1:0.2"]))
    assert [w.span(0) for w in found.windows] == [
        (0, 2_500_000_000),
        (7_000_000_000, END_OF_TIME),
        (0, 1_000_000_000),
        (100_000_000, 200_000_000),  # decimal, not binary: 0.1 s is 100 000 000 ns exactly
    ]
    found, _ = switch(ros1(active=[{"from": 1, "to_time": 1700000000}]))  # the kinds may mix
    assert found.windows[0].span(1_699_999_990_000_000_000) == (1_699_999_991_000_000_000, 1_700_000_000_000_000_000)


def test_a_ros2_file_with_a_list_of_window_mappings_gets_a_warning() -> None:
    config = parse_chain(ros2(active=[{"from": 1, "to": 2}]), "chain.yaml")
    assert len(config.warnings) == 1 and "rcl" in config.warnings[0] and "'12.5:40.0'" in config.warnings[0]
    assert config.warnings[0].startswith("chain.yaml:")
    assert not parse_chain(ros2(active={"from": 1, "to": 2}), "chain.yaml").warnings  # nested parameters: fine
    assert not parse_chain(ros1(active=[{"from": 1, "to": 2}]), "chain.yaml").warnings


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"active": []}, "empty list leaves the filter off throughout"),
        ({"active": [{"from": 5, "to": 2}]}, "ends before it begins"),
        ({"active": [{"from": 5, "to": 5}]}, "ends before it begins"),
        ({"active": [{"form": 5}]}, "unexpected key 'form' in a window; did you mean 'from'?"),
        ({"active": [{"from": 1, "from_time": 2}]}, "give from or from_time, not both"),
        ({"active": [{"from": -1}]}, "from must be at least 0"),
        ({"active": [{"from": ".nan"}]}, "from must be a finite number of seconds"),
        ({"active": [{"to": True}]}, "to must be a finite number of seconds"),
        ({"active": ["5"]}, "write FROM:TO"),
        ({"active": ["a:5"]}, "'a' is not a number of seconds"),
        ({"active": [3]}, "each window is a mapping"),
        ({"when": "/dock"}, "write a mapping"),
        ({"when": {"equals": True}}, "needs topic"),
        ({"when": {"topic": "/d"}}, "give a test"),
        ({"when": {"topic": "/d", "equals": 1, "in": [1]}}, "give one test"),
        ({"when": {"topic": "/d", "equal": 1}}, "unexpected key 'equal'; did you mean 'equals'?"),
        ({"when": {"topic": "/d", "field": "a..b", "equals": 1}}, "field must name a field"),
        ({"when": {"topic": "/d", "in": 3}}, "in takes a list"),
        ({"when": {"topic": "/d", "in": [[1]]}}, "takes a bool, a number or a string"),
        ({"when": {"topic": "/d", "above": "x"}}, "above takes a number"),
        ({"when": {"topic": "/d", "above": 2, "below": 1}}, "leave no value between them"),
    ],
)
def test_mistakes_are_one_line_with_file_and_line(extra: dict, message: str) -> None:
    text = ros1(**extra).replace("'.nan'", ".nan")
    with pytest.raises(ScanbatchError) as caught:
        parse_chain(text, "chain.yaml")
    assert message in str(caught.value)
    assert str(caught.value).startswith("chain.yaml:")
    assert "\n" not in str(caught.value)


def test_errors_name_the_line_of_the_key() -> None:
    text = (
        "scan_filter_chain:\n- name: r\n  type: laser_filters/LaserScanRangeFilter\n  active:\n  - {from: 5, to: 1}\n"
    )
    with pytest.raises(ScanbatchError, match=r"^chain\.yaml:5: filter 'r': active"):
        parse_chain(text, "chain.yaml")


def test_only_a_chains_own_entries_take_the_keys() -> None:
    nested = {
        "name": "m",
        "type": "laser_filters/LaserArrayFilter",
        "params": {
            "range_filter_chain": [
                {
                    "name": "med",
                    "type": "filters/MultiChannelMedianFilterFloat",
                    "active": ["1:2"],
                    "params": {"number_of_observations": 3},
                }
            ]
        },
    }
    with pytest.raises(ScanbatchError, match="unexpected key 'active'"):
        FilterChain(parse_chain(yaml.safe_dump({"scan_filter_chain": [nested]}), "chain.yaml"))
    with pytest.raises(ScanbatchError, match="unexpected key 'whenever'"):
        parse_chain(ros1(whenever={"topic": "/d"}), "chain.yaml")


def test_a_chain_without_the_keys_has_no_switches() -> None:
    config = parse_chain(ros1(), "chain.yaml")
    assert config.switches == {}
    assert not FilterChain(config).switched


def test_active_option() -> None:
    windows = parse_active_options(["r=1:2", "r=5:", "box=:3", "a=b=1.5:2"])
    assert windows["r"] == (Window(Bound(1_000_000_000), Bound(2_000_000_000)), Window(Bound(5_000_000_000)))
    assert windows["box"] == (Window(Bound(0), Bound(3_000_000_000)),)
    assert windows["a=b"] == (Window(Bound(1_500_000_000), Bound(2_000_000_000)),)  # a name may hold '='
    for bad, message in (
        ("r", "write NAME=FROM:TO"),
        ("=1:2", "write NAME=FROM:TO"),
        ("r=2:1", "ends before"),
        ("r=-1:2", "at least 0"),
        ("r=x:2", "not a number"),
    ):
        with pytest.raises(ScanbatchError, match=message) as caught:
            parse_active_options([bad])
        assert str(caught.value).startswith("--active ")


def test_active_option_replaces_the_files_windows_and_keeps_its_condition() -> None:
    _, config = switch(ros1(active=["1:2"], when={"topic": "/d", "equals": True}))
    windows = parse_active_options(["r=10:20"])
    check_active([config], windows)
    changed = with_active(config, windows)
    assert changed.switches["r"].windows == (Window(Bound(10_000_000_000), Bound(20_000_000_000)),)
    assert changed.switches["r"].condition == config.switches["r"].condition
    assert config.switches["r"].windows[0].span(0) == (1_000_000_000, 2_000_000_000)  # the original is unchanged
    plain = parse_chain(ros1(), "chain.yaml")  # a filter without windows gets them
    assert with_active(plain, windows).switches["r"].windows == windows["r"]
    with pytest.raises(ScanbatchError, match=r"--active rr: no filter of that name in the chain; did you mean 'r'\?"):
        check_active([plain], parse_active_options(["rr=1:2"]))


def test_check_shows_windows_and_conditions() -> None:
    text = ros1(
        active=[{"from": 12.5, "to": 40.0}, {"from_time": 1700000012.5}],
        when={"topic": "/odom", "field": "twist.twist.linear.x", "above": -0.1, "below": 0.1},
    )
    chain = FilterChain(parse_chain(text, "chain.yaml"))
    lines = parameters_text(chain).splitlines()
    assert lines[1] == "    active: [12.5 s, 40 s), [epoch 1700000012.5, end)"
    assert lines[2] == "    when: /odom: twist.twist.linear.x > -0.1 and < 0.1"
    entry = chain_parameters(chain)[0]
    assert entry["active"] == [{"from": 12.5, "to": 40.0}, {"from_time": 1700000012.5, "to": None}]
    assert entry["when"] == {"topic": "/odom", "field": "twist.twist.linear.x", "above": -0.1, "below": 0.1}
    overridden = FilterChain(with_active(chain.config, parse_active_options(["r=1:2"])))
    assert "    active: [1 s, 2 s)  (--active)" in parameters_text(overridden).splitlines()
    equals = FilterChain(parse_chain(ros1(when={"topic": "/mode", "in": ["dock", 3]}), "chain.yaml"))
    assert "    when: /mode: data in ['dock', 3]" in parameters_text(equals).splitlines()


def test_switches_warn_nothing_in_a_ros1_file() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        config = parse_chain(ros1(active=[{"from": 1}], when={"topic": "/d", "equals": "on"}), "chain.yaml")
    assert not config.warnings
