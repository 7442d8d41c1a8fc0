# Any single top-level key holds the chain, and node parameters may sit beside it.
tf_message_filter_target_frame: base_link
my_front_laser_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {upper_threshold: 6}
