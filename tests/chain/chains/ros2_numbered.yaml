# ROS 2 layout: <node>: ros__parameters: filter1, filter2, ..., ordered by the number, not by the file.
scan_to_scan_filter_chain:
  ros__parameters:
    filter3:
      name: last
      type: laser_filters/LaserScanRangeFilter
      params: {lower_threshold: 0.1}
    filter2:
      name: second
      type: laser_filters/LaserScanIntensityFilter
      params:
        lower_threshold: 100.
        upper_threshold: 10000.
        disp_histogram: 0
    filter1:
      name: first
      type: laser_filters/LaserScanRangeFilter
      params:
        use_message_range_limits: false
        lower_threshold: 0.5
        upper_threshold: 1.0
        lower_replacement_value: -.inf
        upper_replacement_value: .inf
