- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.2}
