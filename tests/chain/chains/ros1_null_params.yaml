# Only comments under params (laser_filters' own range_filter.yaml looks like this): params is null.
scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params:
    # lower_threshold: 0.5
    # upper_threshold: 1.0
