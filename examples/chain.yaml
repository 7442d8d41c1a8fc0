# A typical laser_filters chain, exactly as laser_filters' scan_to_scan_filter_chain reads it:
# drop readings nearer than 0.2 m or beyond 6 m (the laser's reliable span here), then speckles, then the
# mixed pixels at depth edges, then fill the out-of-range gaps (NaN stays NaN: InterpolationFilter skips it).
scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params:
    use_message_range_limits: false
    lower_threshold: 0.2
    upper_threshold: 6.0
    lower_replacement_value: .nan
    upper_replacement_value: .inf
- name: speckle
  type: laser_filters/LaserScanSpeckleFilter
  params:
    filter_type: 0
    max_range: 5.0
    max_range_difference: 0.1
    filter_window: 2
- name: shadows
  type: laser_filters/ScanShadowsFilter
  params:
    min_angle: 10
    max_angle: 170
    neighbors: 1
    window: 1
- name: interpolation
  type: laser_filters/InterpolationFilter
