# The docking run (examples/docking/make_docking.py, docking.mcap): the box in front of the robot is cleared
# only while /docking/active is true, so that the charger's plate it docks against is no obstacle then; the
# rest of the time whatever stands there is seen. `scanbatch check` shows the condition.
scan_filter_chain:
- name: dock_box
  type: laser_filters/LaserScanBoxFilter
  when: {topic: /docking/active, equals: true}
  params: {box_frame: base_link, min_x: 0.1, max_x: 1.0, min_y: -0.4, max_y: 0.4, min_z: -0.5, max_z: 0.5}
