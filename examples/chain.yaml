# A typical laser_filters chain, exactly as laser_filters' scan_to_scan_filter_chain reads it.
scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params:
    use_message_range_limits: false
    lower_threshold: 0.1
    upper_threshold: 10.0
    lower_replacement_value: .nan
    upper_replacement_value: .inf
- name: dark
  type: laser_filters/LaserScanIntensityFilter
  params:
    lower_threshold: 500
    upper_threshold: 100000
