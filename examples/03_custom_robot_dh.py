"""A robot that is not built in, defined by its DH table in the cell file, sealing a plate seam.

What it shows:

* `robot: {name: ..., dh: [...]}` in cell.yaml (standard DH, mm and degrees, one row per
  joint: T_i = Rz(q_i + theta_offset) Tz(d) Tx(a) Rx(alpha)); seamgen generates a URDF with
  cylinder links for it (docs/robots.md#dh-tables);
* that the generated chain reproduces the table: the flange pose from `Chain` against a
  plain product of the DH matrices written out here;
* the IK at the first seam pose: the distinct arm configurations among the solutions
  `Chain.ik_all` finds (shoulder left/right x elbow up/down x wrist flip: at most 8 for
  this arm; with +-360 deg joints each also has copies 360 deg apart);
* the `search` planner on a 200 mm straight seam, with the tracking against the cell's
  position tolerance.

The arm is a Universal Robots UR5e. Its standard DH table is Universal Robots' own ("DH
parameters for calculations of kinematics and dynamics", universal-robots.com, UR5e row:
d1 162.5, a2 -425, a3 -392.2, d4 133.3, d5 99.7, d6 99.6 mm, alpha 90, 0, 0, 90, -90, 0 deg;
the UR5e model of Peter Corke's Robotics Toolbox, models/DH/UR5e.py, has the same numbers
with a3 -392.25 mm); joint ranges +-360 deg and joint speeds 180 deg/s are the UR5e data
sheet's. Link cylinders of 45 mm radius stand in for the arm's tubes.

A spherical-wrist table (PUMA 560, KUKA-like) works too: its generated link 4 and link 6
cylinders meet at the wrist centre, a contact no joint motion can undo, and the collision
scene skips such pairs (tests/test_dh_robots.py plans a PUMA 560).

    .venv/bin/python examples/03_custom_robot_dh.py [OUT]

OUT (default: a new temporary folder) receives cell/ and the run folder run/ (check it with
`seamgen check OUT/run`). Exit code 0 when the plan passes every quality gate, 1 otherwise.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from seamgen.plan.stage import plan
from seamgen.robots.kinematics import Chain
from seamgen.runfolder import write_run
from seamgen.workcell import cell_to_yaml_dict, load_workcell

# UR5e, standard DH: (alpha deg, a mm, d mm); theta offsets 0, every joint +-360 deg, 180 deg/s
UR5E = [
    (90, 0.0, 162.5),
    (0, -425.0, 0.0),
    (0, -392.2, 0.0),
    (90, 0.0, 133.3),
    (-90, 0.0, 99.7),
    (0, 0.0, 99.6),
]
LINK_RADIUS_MM = 45
# elbow bent, nozzle pointing down; A5 = -90 keeps the wrist away from its singularity (A5 = 0)
HOME_DEG = [0, -90, 90, -90, -90, 0]


def cell_yaml() -> str:
    rows = "\n".join(
        f"    - {{alpha_deg: {al:g}, a_mm: {a:g}, theta_offset_deg: 0, d_mm: {d:g}, lower_deg: -360, upper_deg: 360, "
        f"velocity_deg_s: 180, link_radius_mm: {LINK_RADIUS_MM}}}"
        for al, a, d in UR5E)
    return (
        "robot:\n"
        "  name: ur5e\n"
        "  dh:   # standard DH, T = Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)\n" + rows + "\n"
        "base: {xyz_mm: [0, 0, 0], rpy_deg: [0, 0, 0]}\n"
        "# a 400 x 300 mm plate on a 50 mm fixture, 0.45 m in front of the robot\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [450, 0, 50], rpy_deg: [0, 0, 0]}\n"
        "tool: {tcp_mm: [0, 0, 150], nozzle_radius_mm: 5, nozzle_length_mm: 40, body_radius_mm: 25}\n"
        "process: {speed_mm_s: 100, standoff_mm: 5, position_tolerance_mm: 0.5, axis_tolerance_deg: 2, clearance_mm: 10}\n"
        "seams: [{file: seam.csv}]\n"
        f"home_deg: {HOME_DEG}\n"
    )


def write_cell(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    plate = trimesh.creation.box(extents=(400.0, 300.0, 2.0))
    plate.apply_translation([0.0, 0.0, -1.0])  # top face at z = 0 of the body frame
    plate.export(folder / "body.stl")
    ys = np.linspace(-100.0, 100.0, 11)  # 200 mm across the robot's front
    (folder / "seam.csv").write_text("x,y,z\n" + "".join(f"0.000,{y:.3f},0.000\n" for y in ys))
    (folder / "cell.yaml").write_text(cell_yaml())
    return folder / "cell.yaml"


def dh_flange(q: np.ndarray) -> np.ndarray:
    """The flange pose as the plain product of the table's DH matrices (m)."""
    T = np.eye(4)
    for qi, (al, a, d) in zip(q, UR5E):
        al = np.radians(al)
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a / 1000 * ct],
                          [st, ct * ca, -ct * sa, a / 1000 * st],
                          [0, sa, ca, d / 1000],
                          [0, 0, 0, 1.0]])
    return T


def arm_configurations(sols: np.ndarray) -> np.ndarray:
    """The solutions with each joint wrapped to [-180, 180) deg, duplicates dropped."""
    wrapped = (sols + np.pi) % (2 * np.pi) - np.pi
    keep: list[np.ndarray] = []
    for q in wrapped:
        if all(np.abs((q - k + np.pi) % (2 * np.pi) - np.pi).max() > 1e-3 for k in keep):
            keep.append(q)
    return np.array(keep).reshape(-1, sols.shape[1])


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path(tempfile.mkdtemp(prefix="seamgen-example03-"))
    cell = write_cell(out / "cell")
    wc = load_workcell(None, None, cell)
    print(f"robot {wc.robot.name}: {wc.robot.n} joints from the DH table in {cell}")

    # the generated URDF against the table, at random joint angles inside the limits
    rng = np.random.default_rng(0)
    Q = rng.uniform(wc.chain.lower, wc.chain.upper, size=(200, wc.chain.n))
    bare = Chain(wc.robot)  # no base, no tool: the flange of the table
    dev = max(np.linalg.norm(bare.flange(q)[:3, 3] - dh_flange(q)[:3, 3]) for q in Q) * 1000
    print(f"FK of the generated URDF vs the DH product: max flange position difference {dev:.1e} mm "
          f"(200 random configurations)")

    leg = wc.legs[0]
    target = leg.frames[0]
    sols = wc.chain.ik_all(target)
    configs = arm_configurations(sols)
    print(f"IK at the first seam pose: {len(sols)} solutions in the +-360 deg ranges, "
          f"{len(configs)} distinct arm configurations (deg, wrapped to +-180):")
    print("        A1       A2       A3       A4       A5       A6   TCP error mm")
    for q in configs:
        miss = np.linalg.norm(wc.chain.fk(q)[:3, 3] - target[:3, 3]) * 1000
        print("  " + " ".join(f"{v:8.2f}" for v in np.degrees(q)) + f"   {miss:.1e}")

    planned = plan(wc, "search")
    m = planned.metrics
    tol = wc.cell.process.position_tolerance_mm
    write_run(out / "run", cell_to_yaml_dict(wc.cell), planned.trajectory, m)
    if "tracking_error_mm" not in m:  # no seam got a path: only the reasons
        for s in m["seams"]:
            print(f"seam {s['id']}: FAIL: {s['reason']}")
        return 1
    print(f"plan (search) on {leg.length * 1000:.0f} mm ({len(leg.s)} samples): "
          f"tracking max {m['tracking_error_mm']['max']:.4f} mm (tolerance {tol:g} mm), "
          f"axis max {m['axis_error_deg']['max']:.4f} deg, min clearance {m['min_clearance_mm']} mm, "
          f"joint limit margin {m['joint_limit_margin_deg']} deg, min wrist angle {m['min_wrist_angle_deg']} deg, "
          f"collisions {m['collisions']}, wall {m['wall_s']:.1f} s")
    q = planned.trajectory["q"]
    print(f"joints at the seam start (deg): {' '.join(f'{v:.2f}' for v in np.degrees(q[0]))}")
    print(f"joints at the seam end   (deg): {' '.join(f'{v:.2f}' for v in np.degrees(q[-1]))}")
    for s in m["seams"]:
        print(f"seam {s['id']}: {'ok' if s['ok'] else 'FAIL: ' + s['reason']}")
    print(f"run folder: {out / 'run'}")
    return 0 if planned.ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
