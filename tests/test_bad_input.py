"""Every kind of bad input: exit 2, one line on stderr naming the file/line/field, no
traceback, and no run folder left behind."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import line_seam, run_cli, write_plate, write_seam


def _cell(tmp, text):
    (tmp / "cell.yaml").write_text(text)
    return tmp / "cell.yaml"


BASE_CELL = "robot: kr16\nbody: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\nseams: [{file: seam.csv}]\n"


def case_missing_body(t):
    write_seam(t / "seam.csv", line_seam())
    return [t / "nope.stl", t / "seam.csv"], "nope.stl: mesh file not found"


def case_garbage_stl(t):
    (t / "body.stl").write_bytes(b"\x00\xff garbage" * 37)
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.stl", t / "seam.csv"], "body.stl: not a valid STL file"


def case_random_bytes_stl(t):
    (t / "body.stl").write_bytes(np.random.default_rng(0).bytes(3000))
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.stl", t / "seam.csv"], "body.stl: not a valid STL file (neither binary STL: 3000 bytes is not"


def case_stl_text_then_binary(t):  # starts like ASCII STL, binary bytes past what is sniffed
    (t / "body.stl").write_bytes(b"solid plate\n" + b" " * 70_000 + np.random.default_rng(1).bytes(3000))
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.stl", t / "seam.csv"], "body.stl: not a valid STL file (it holds bytes that are not text"


def case_random_bytes_obj(t):
    (t / "body.obj").write_bytes(np.random.default_rng(2).bytes(3000))
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.obj", t / "seam.csv"], "body.obj: not a valid OBJ file"


def case_random_bytes_ply(t):
    (t / "body.ply").write_bytes(np.random.default_rng(3).bytes(3000))
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.ply", t / "seam.csv"], "body.ply: not a valid PLY file"


def case_empty_file(t):
    (t / "body.stl").write_bytes(b"")
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.stl", t / "seam.csv"], "body.stl: mesh file is empty"


def case_no_triangles(t):
    (t / "body.stl").write_text("solid empty\nendsolid empty\n")
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.stl", t / "seam.csv"], "body.stl: file holds no triangles"


def case_wrong_suffix(t):
    (t / "body.txt").write_text("hello")
    write_seam(t / "seam.csv", line_seam())
    return [t / "body.txt", t / "seam.csv"], "body.txt: unsupported mesh format '.txt' (use .stl, .obj, .ply)"


def case_nan(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y,z\n0,0,0\nnan,1,0\n5,0,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:3: column 'x': 'nan' is not finite"


def case_text_in_number(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("# comment\nx,y,z\n0,0,0\n10,abc,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:4: column 'y': 'abc' is not a number"


def case_one_point(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y,z\n0,0,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:2: seam 'seam1' has only one point (need at least 2)"


def case_off_surface(t):
    write_plate(t / "body.stl")
    pts = line_seam()
    pts[10] = (pts[10][0], pts[10][1], 20.0)  # 20 mm above the plate
    write_seam(t / "seam.csv", pts)
    return [t / "body.stl", t / "seam.csv"], "seam.csv:12: seam 'seam1': point is 20.0 mm from the body surface (max_offset 5 mm)"


def case_units_mistake(t):  # a file in metres that the cell says is in mm (without a cell, metres are detected)
    write_plate(t / "body.stl", size_mm=(0.6, 0.4, 0.002))
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL)
    return ["--cell", c], "body.stl: body is 0.0006 m across with units 'mm': a units mistake? (set body.units: m in the cell)"


def case_missing_column(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y\n0,0\n10,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:1: header lacks column 'z' (need x,y,z in mm)"


def case_duplicate_point(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y,z\n0,0,0\n10,0,0\n10,0,0\n20,0,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:4: seam 'seam1': point repeats the previous one"


def case_partial_normals(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y,z,nx\n0,0,0,1\n10,0,0,1\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:1: give all of nx,ny,nz or none"


def case_row_length(t):
    write_plate(t / "body.stl")
    (t / "seam.csv").write_text("x,y,z\n0,0,0\n10,0\n")
    return [t / "body.stl", t / "seam.csv"], "seam.csv:3: expected 3 values, found 2"


def case_missing_seam(t):
    write_plate(t / "body.stl")
    return [t / "body.stl", t / "none.csv"], "none.csv: seam file not found"


def case_unknown_robot(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    return ["--robot", "kr999", t / "body.stl", t / "seam.csv"], "robot: unknown robot 'kr999'; built-ins: kr16, kr120, kr210, irb140"


def case_bad_yaml_key(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL + "process: {speed_mm_s: 100, sped: 3}\n")
    return ["--cell", c], "cell.yaml:4: process.sped: unknown key"


def case_yaml_syntax(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, "robot: kr16\nbody: {mesh: body.stl\nseams: [\n")
    return ["--cell", c], "cell.yaml:3: not valid YAML"


def case_negative_speed(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL + "process: {speed_mm_s: -5}\n")
    return ["--cell", c], "cell.yaml:4: process.speed_mm_s: Input should be greater than 0"


def case_home_length(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL + "home_deg: [0, -90, 90]\n")
    return ["--cell", c], "home_deg: home_deg needs 6 values, has 3"


def case_missing_cell(t):
    return ["--cell", t / "nocell.yaml"], "nocell.yaml: cell file not found"


def case_missing_urdf(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL.replace("robot: kr16", "robot: arms/missing.urdf"))
    return ["--cell", c], f"robot: URDF file not found: {t / 'arms' / 'missing.urdf'}"


def case_garbage_link_mesh(t):  # a URDF whose collision mesh is random bytes
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    (t / "link.stl").write_bytes(np.random.default_rng(4).bytes(2000))
    (t / "arm.urdf").write_text(
        '<robot name="a"><link name="base"/><link name="l1"><collision><geometry><mesh filename="link.stl"/>'
        '</geometry></collision></link><joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>')
    c = _cell(t, BASE_CELL.replace("robot: kr16", "robot: arm.urdf"))
    return ["--cell", c], "link.stl: not a valid STL file"


def case_unreachable(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL.replace("[1000, 0, 500]", "[4000, 0, 500]"))
    return ["--cell", c], "seams: seam 'seam1' is unreachable by robot 'kr16': no joint solution at s = 0 mm"


# a PUMA-like DH table, one flow mapping a line (cell.yaml line 3 + row index)
DH_ROWS = [(90, 0, 672), (0, 431.8, 0), (-90, 20.3, 150.05), (90, 0, 431.8), (-90, 0, 0), (0, 0, 56.25)]


def _dh_cell(t, rows, limits=None):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    lines = [f"    - {{alpha_deg: {al}, a_mm: {a}, d_mm: {d}" + (f", {limits[k]}" if limits and k in limits else "") + "}"
             for k, (al, a, d) in enumerate(rows)]
    return _cell(t, "robot:\n  name: puma\n  dh:\n" + "\n".join(lines) + "\n" + BASE_CELL.split("\n", 1)[1])


def case_dh_limits_reversed(t):
    c = _dh_cell(t, DH_ROWS, {1: "lower_deg: 45, upper_deg: -225"})
    return ["--cell", c], "cell.yaml:5: robot.dh.1.upper_deg: lower_deg must be below upper_deg (lower_deg 45, upper_deg -225)"


def case_dh_five_rows(t):
    c = _dh_cell(t, DH_ROWS[:5])
    return ["--cell", c], "cell.yaml:3: robot.dh: a DH table needs 6 rows, one per joint; this one has 5"


def case_dh_row_lacks_a_field(t):
    c = _dh_cell(t, DH_ROWS)
    c.write_text(c.read_text().replace("a_mm: 20.3, ", ""))
    return ["--cell", c], "cell.yaml:6: robot.dh.2.a_mm: Field required"


def case_dh_unknown_key(t):
    c = _dh_cell(t, DH_ROWS, {3: "radius_mm: 40"})
    return ["--cell", c], "cell.yaml:7: robot.dh.3.radius_mm: unknown key"


def case_robot_neither_name_nor_table(t):
    write_plate(t / "body.stl")
    write_seam(t / "seam.csv", line_seam())
    c = _cell(t, BASE_CELL.replace("robot: kr16", "robot: 16"))
    return ["--cell", c], "cell.yaml:1: robot: give a built-in robot name, a path to a .urdf file or a DH table"


CASES = [v for k, v in sorted(globals().items()) if k.startswith("case_")]


@pytest.fixture(scope="module")
def outcome(tmp_path_factory):
    """outcome(case) -> (folder, expected part, exit code, stdout, stderr) of `seamgen plan`
    on the case's files, run once per case (the distinct-messages test reuses them)."""
    done: dict = {}

    def get(case):
        if case not in done:
            t = tmp_path_factory.mktemp(case.__name__)
            args, needle = case(t)
            done[case] = (t, needle, *run_cli(["plan", *args, "--out", t / "run"]))
        return done[case]

    return get


@pytest.mark.parametrize("case", CASES, ids=[c.__name__[5:] for c in CASES])
def test_bad_input_exits_2_with_one_line(case, outcome):
    t, needle, code, out, err = outcome(case)
    assert code == 2, (out, err)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("error: ") and needle in lines[0], lines[0]
    assert "valid string" not in lines[0]  # a bad DH table is not reported as a bad robot name
    assert "module" not in lines[0].lower() and "Error:" not in lines[0]  # no Python internals
    assert not (t / "run").exists()
    assert not any(p.name.startswith(".run") for p in t.iterdir())


def test_each_kind_has_its_own_message(outcome):
    """No two kinds of bad input collapse into one message (the case folder aside)."""
    messages = {}
    for case in CASES:
        t, _, _, _, err = outcome(case)
        messages.setdefault(err.strip().replace(str(t), "CASE"), []).append(case.__name__)
    assert [names for names in messages.values() if len(names) > 1] == []
    assert len(messages) == len(CASES) >= 15
