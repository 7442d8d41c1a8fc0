# laser_filters' noetic multiple_filters_example.yaml passes ROS 2's disp_histogram to a ROS1 chain.
scan_filter_chain:
- name: dark
  type: laser_filters/LaserScanIntensityFilter
  params:
    lower_threshold: 100
    upper_threshold: 10000
    disp_histogram: 0
