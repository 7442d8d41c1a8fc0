"""The table of families (scanbatch/io/families.py): every family told by its bytes, named by its output suffix,
opened by its row, and nothing else dispatching on the family."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest
from conftest import DATA

import scanbatch
from scanbatch.errors import ScanbatchError, UnreadableInputError
from scanbatch.io import (
    FAMILIES,
    MCAP,
    ROSBAG1,
    ROSBAG2,
    STDIO,
    TABLE,
    SourceInfo,
    detect_input,
    family_of,
    open_reader,
    open_writer,
    output_family,
)


def test_one_row_per_family_in_the_order_format_lists_them():
    assert tuple(f.name for f in TABLE) == FAMILIES == (MCAP, ROSBAG1, ROSBAG2)
    assert {f.name: f.compressions for f in TABLE} == {
        MCAP: ("none", "lz4", "zstd"),
        ROSBAG1: ("none", "bz2", "lz4"),
        ROSBAG2: ("none", "zstd"),
    }
    assert {f.name: f.output_suffix for f in TABLE} == {MCAP: ".mcap", ROSBAG1: ".bag", ROSBAG2: ""}
    assert [f.name for f in TABLE if f.streams] == [MCAP] and family_of(ROSBAG2).storages == ("mcap", "sqlite3")


def test_every_family_is_told_by_its_content_not_its_name(tmp_path):
    mcap = tmp_path / "a.bag"  # misnamed on purpose
    shutil.copyfile(DATA / "rosbag2" / "rosbag2_tests-mcap-cdr_test" / "cdr_test_0.mcap", mcap)
    bag = tmp_path / "b.mcap"
    shutil.copyfile(DATA / "ros1" / "rosbag.js-example-lz4.bag", bag)
    assert detect_input(str(mcap)) == (MCAP, mcap)
    assert detect_input(str(bag)) == (ROSBAG1, bag)
    folder = DATA / "rosbag2" / "rosbag2_tests-sqlite3-cdr_test"
    assert detect_input(str(folder)) == (ROSBAG2, folder)
    storage = folder / "cdr_test_0.db3"
    assert detect_input(str(storage)) == (ROSBAG2, folder)  # a storage file of a bag: the whole bag
    lone = tmp_path / "lone.db3"
    shutil.copyfile(storage, lone)
    assert detect_input(str(lone)) == (ROSBAG2, lone)
    assert detect_input(STDIO) == (MCAP, Path(STDIO))


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"", "empty file, not a recording"),
        (b"hello world, nothing here", "not an MCAP file, ROS1 bag or ROS 2 bag"),
        (b"#ROSBAG V1.2\n...", "'#ROSBAG V1.2' is not supported; only ROS1 bag format 2.0 is"),
    ],
)
def test_what_no_family_reads(tmp_path, content, words):
    path = tmp_path / "x"
    path.write_bytes(content)
    with pytest.raises(UnreadableInputError, match=words):
        detect_input(str(path))


def test_output_names(tmp_path):
    assert [output_family(name, None) for name in ("a.mcap", "a.MCAP", "a.bag", "folder", "-")] == [
        MCAP,
        MCAP,
        ROSBAG1,
        ROSBAG2,
        MCAP,
    ]
    assert output_family("a.bag", "mcap") == MCAP  # --format decides
    assert (
        output_family("/dev/null", None, stream=True) == MCAP and output_family("x.bag", None, stream=True) == ROSBAG1
    )
    with pytest.raises(ScanbatchError, match=r"cannot tell the output format from '.db3'; use .mcap, .bag, no ext"):
        output_family("a.db3", None)


def test_only_the_streaming_family_writes_to_stdout():
    source = SourceInfo(family=MCAP, path="in.mcap")
    for name in (ROSBAG1, ROSBAG2):
        with pytest.raises(ScanbatchError, match="only MCAP can be written to stdout"):
            open_writer(None, name, source)


def test_each_row_opens_its_family_s_reader():
    for path, reader_class in (
        (DATA / "ros1" / "rosbag.js-example-bz2.bag", "Rosbag1Reader"),
        (DATA / "rosbag2" / "rosbag2_tests-mcap-cdr_test", "McapBagReader"),
        (DATA / "rosbag2" / "rosbag2_tests-sqlite3-cdr_test", "SqliteBagReader"),
        (DATA / "rosbag2" / "rosbag2_tests-mcap-cdr_test" / "cdr_test_0.mcap", "McapBagReader"),
    ):
        with open_reader(str(path)) as reader:
            assert type(reader).__name__ == reader_class


def test_nothing_outside_io_dispatches_on_a_family_or_imports_io_s_insides():
    """Outside scanbatch.io, no module compares a family's name (MCAP, ROSBAG1, ROSBAG2: what a family can do is
    in its row) and every import of io goes through the package face."""
    package = Path(scanbatch.__file__).parent
    offences = []
    for path in package.rglob("*.py"):
        if package / "io" in path.parents:
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("scanbatch.io."):
                offences.append(f"{path.name}: imports {node.module}")
            if isinstance(node, ast.Compare) and any(
                isinstance(n, ast.Name) and n.id in {"MCAP", "ROSBAG1", "ROSBAG2"}
                for n in [node.left, *node.comparators]
            ):
                offences.append(f"{path.name}:{node.lineno}: compares a family")
    assert offences == []
