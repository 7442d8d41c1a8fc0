"""scanbatch from Python: read a recording's scans as numpy batches, run a chain on them, filter a whole file.

python examples/api.py [OUT_DIR]        (make test runs it: tests/api/test_example.py)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import scanbatch

HERE = Path(__file__).resolve().parent
RECORDING = HERE / "office.mcap"  # 10 s of a 720-beam lidar at 40 Hz, with /tf (examples/make_example.py)
CHAIN = HERE / "chain.yaml"

# A frame-aware filter, as YAML text: remove the beams that hit the robot's own body (base_link's footprint).
FOOTPRINT = """
scan_filter_chain:
- name: body
  type: laser_filters/LaserScanFootprintFilter
  params: {inscribed_radius: 0.3}
"""


def main(out_dir: Path) -> None:
    with scanbatch.open(RECORDING) as rec:
        print(f"{rec.path}: {rec.format}")
        for name, topic in rec.topics.items():
            print(f"  {name}: {topic.type} [{topic.encoding}], {topic.count} messages")

        # Every scan of /scan as batches: arrays of one beam count, in the recording's (time) order.
        chain = scanbatch.load_chain(CHAIN)  # read as ROS reads it: ROS1 layout, Noetic's behaviour
        kept = changed = 0
        for batch in rec.scans("/scan", batch_size=128):
            assert batch.ranges.dtype == np.float32 and batch.stamps_ns.dtype == np.int64
            out = chain.apply(batch)  # the speckle filter keeps its window across calls
            kept += int(out.passed.sum())
            changed += sum(stats.beams_changed for stats in out.stats)
        print(f"chain {CHAIN.name}: {kept} scans out, {changed} beam changes by the filters")
        print("  " + ", ".join(f"{s.name}: {s.beams_changed}" for s in chain.stats))

        # Frame-aware filters look the scans' frames up: in the recording's own transforms ...
        body = scanbatch.load_chain(FOOTPRINT)
        transforms = rec.transforms()
        first = next(rec.scans("/scan"))
        out = body.apply(first, transforms)
        print(f"footprint with the recording's /tf: {int(np.isnan(out.batch.ranges).sum())} beams on the body")
        # ... or in static ones given here (parent, child, x, y, z, yaw, pitch, roll), as static_transform_publisher
        static = scanbatch.static_transforms(("base_link", "laser", 0.2, 0.0, 0.3, 0.0, 0.0, 0.0))
        out = scanbatch.load_chain(FOOTPRINT).apply(first, static)
        print(f"footprint with a static transform: {int(out.passed.sum())} of {len(first)} scans passed")

    # The whole recording, as `scanbatch filter` does it: every original kept, /scan_filtered added.
    summary = scanbatch.filter_recording(RECORDING, out_dir / "office_filtered.mcap", chain=CHAIN, force=True)
    (scans,) = summary.topics
    print(f"{summary.output}: {summary.messages_written} messages, {scans.output_topic} {scans.scans_out} scans")
    print(f"  the chain changed {100 * scans.changed_share:.1f}% of the beams")

    try:
        scanbatch.load_chain("scan_filter_chain:\n- name: r\n  type: laser_filters/NoSuchFilter\n")
    except scanbatch.ScanbatchError as err:  # what the command line exits 2 for
        print(f"refused (exit code {err.exit_code}): {err}")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as folder:
            main(Path(folder))
