scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {upper_threshold: 2.0, upper_replacement_value: .nan}
- name: dark
  type: laser_filters/LaserScanIntensityFilter
  enabled: false
  params: {lower_threshold: 20000}
