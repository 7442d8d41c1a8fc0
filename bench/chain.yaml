# The benchmark chain (issue 6): range + speckle + shadows + interpolation.
scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.05, upper_threshold: 11.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
- name: speckle
  type: laser_filters/LaserScanSpeckleFilter
  params: {filter_type: 0, max_range: 5.0, max_range_difference: 0.1, filter_window: 2}
- name: shadows
  type: laser_filters/ScanShadowsFilter
  params: {min_angle: 10, max_angle: 170, neighbors: 1, window: 1}
- name: interpolation
  type: laser_filters/InterpolationFilter
