# ROS1 layout: the node's chain parameter holding a list of filters.
scan_filter_chain:
- name: near
  type: laser_filters/LaserScanRangeFilter
  params:
    lower_threshold: 0.3
    upper_threshold: 8.0
- name: shiny
  type: laser_filters/LaserScanIntensityFilter
  params:
    lower_threshold: 200
    upper_threshold: 50000
    invert: false
