# Sill (rocker panel) with a 20 mm step: seam in the R8 inside fillet of an L-profile that
# climbs 20 mm over 87 mm of its length (R90 bends, 20 deg ramp), KUKA KR 16 on the floor.
# On the flats the robot holds 100 mm/s; over the step the wrist cannot (path-shape jerk,
# highest constant speed 78 mm/s), the robot slows down there and the speed-proportional
# dosing follows: check's gate `bead` passes, the constant-speed gate (`dosing: constant`)
# would not.
robot: kr16
base: {xyz_mm: [0, 0, 0], rpy_deg: [0, 0, 0]}
# the sill runs along world y, the wall plane 0.9 m in front of the robot, the floor flange
# toward it; the fillet 0.9 m above the floor (0.92 m after the step), high enough to keep
# the wrist 41 deg or more from singular (at 0.5 m the forearm lines up with the nozzle)
body: {mesh: body.stl, units: mm, xyz_mm: [900, 0, 900], rpy_deg: [0, 0, 90]}
# straight gun, nozzle along the fillet bisector (45 deg down into the corner)
tool: {tcp_mm: [0, 0, 250], tcp_rpy_deg: [0, 0, 0], nozzle_radius_mm: 4, nozzle_length_mm: 80, body_radius_mm: 30}
process: {speed_mm_s: 100, standoff_mm: 5, tilt_deg: 0, axis_tolerance_deg: 2,
          position_tolerance_mm: 0.5, clearance_mm: 10, spacing_mm: 5,
          dosing: speed_proportional}  # the default, written out: the step needs it
planner: {axis_rotation_deg: [-180, 180], axis_rotation_step_deg: 10, wrist_min_deg: 10}
seams: [{file: seam.csv}]
home_deg: [0, -90, 90, 0, 45, 0]  # arm up, wrist and gun 0.17 m clear of the sill
