# A laser_filters chain for examples/office.mcap, exactly as laser_filters' scan_to_scan_filter_chain reads it.
# Each filter has one job, and the order keeps them from undoing each other's work:
# 1. interpolation: fill the laser's own gaps, the beams that came back with no echo (+inf; here a matt black
#    cabinet on the north wall), with the mean of the readings either side. It fills +inf and readings at or
#    beyond range_min/range_max, never NaN. First, so that it fills only what the laser missed (a gap beside a
#    stray echo still takes the mean with it: speckle below removes the echo, not that fill).
# 2. range: keep 0.2 m .. 6 m, the span this laser is trusted in. Cut readings become NaN, never inf: NaN
#    means "no reading" to every later filter and to laser_geometry, and nothing fills it back in.
# 3. speckle: drop the stray echoes (dust, a reflection) that no window of agreeing neighbours supports.
# 4. shadows: drop the mixed pixels at depth edges (veiling points between a near and a far surface).
# `scanbatch check examples/chain.yaml` prints every parameter as the chain runs with it.
scan_filter_chain:
- name: interpolation
  type: laser_filters/InterpolationFilter
- name: range
  type: laser_filters/LaserScanRangeFilter
  params:
    use_message_range_limits: false
    lower_threshold: 0.2
    upper_threshold: 6.0
    lower_replacement_value: .nan
    upper_replacement_value: .nan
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
    min_angle: 10.0
    max_angle: 170.0
    neighbors: 1
    window: 1
