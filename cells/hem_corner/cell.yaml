# Hood-like inner panel lying flat on a fixture, hem seam along the front and right edge
# around a SHARP 90 deg corner (the hem mitred there), KUKA KR 16 on the floor. The seam
# stays one pass with the gun on through the corner (corner_strategy blend, the default:
# rounded by an R4 arc); the robot slows down on the arc and the dosing follows it. The
# seam CSV carries the flange's surface normals: estimated from the mesh at the foot of the
# 2.4 mm hem step they lean up to 12 deg toward the step wall and swing through the corner.
robot: kr16
base: {xyz_mm: [0, 0, 0], rpy_deg: [0, 0, 0]}
# the panel's front edge faces the robot 0.81 m out (world y +0.2 .. -0.19 m along the
# seam), the right edge runs away from it (to 1.13 m), the panel 0.4 m above the floor
body: {mesh: body.stl, units: mm, xyz_mm: [800, 500, 400], rpy_deg: [0, 0, -90]}
tool: {tcp_mm: [0, 0, 250], tcp_rpy_deg: [0, 0, 0], nozzle_radius_mm: 6, nozzle_length_mm: 60, body_radius_mm: 30}
# dosing (speed_proportional) and corners (corner_deg 45, blend, corner_radius_mm 4,
# corner_max_deg 135) keep their defaults
process: {speed_mm_s: 100, standoff_mm: 5, tilt_deg: 0, axis_tolerance_deg: 2,
          position_tolerance_mm: 0.5, clearance_mm: 10, spacing_mm: 5}
planner: {axis_rotation_deg: [-180, 180], axis_rotation_step_deg: 10, wrist_min_deg: 10}
seams: [{file: seam.csv}]
home_deg: [0, -90, 90, 0, 45, 0]
