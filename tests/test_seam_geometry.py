"""Seam resampling, projection, normals and reference frames on analytic surfaces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from seamgen.cell.load import SeamPolyline, load_seams
from seamgen.cell.models import Process
from seamgen.geometry.seam import build_legs, round_corners, split_corners


def _poly(pts_m, normals=None):
    pts_m = np.asarray(pts_m, float)
    return SeamPolyline("s", Path("seam.csv"), pts_m, normals, None, tuple(range(2, 2 + len(pts_m))))


def _plane():
    m = trimesh.creation.box(extents=[1.0, 1.0, 0.002])
    m.apply_translation([0, 0, -0.001])
    return m


def _cylinder(radius=0.3):
    """Outer surface of a closed cylinder along y (normals point away from the axis)."""
    m = trimesh.creation.cylinder(radius=radius, height=0.6, sections=256)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return m


def test_resampling_by_arc_length_on_a_plane():
    pts = np.array([[-0.2, 0, 0], [0.0, 0, 0], [0.2, 0.0, 0]])
    legs = build_legs(_poly(pts), _plane(), np.eye(4), Process(spacing_mm=5, standoff_mm=5))
    assert len(legs) == 1
    leg = legs[0]
    assert leg.length == pytest.approx(0.4, abs=1e-9)
    assert len(leg.s) == 81
    assert np.allclose(np.diff(leg.s), 0.005)
    assert np.allclose(leg.normal, [0, 0, 1], atol=1e-9)
    assert np.allclose(leg.frames[:, :3, 2], [0, 0, -1], atol=1e-9)  # nozzle points into the surface
    assert np.allclose(leg.frames[:, :3, 0], [1, 0, 0], atol=1e-9)  # x along the seam
    assert np.allclose(leg.frames[:, :3, 3] - leg.surface, [0, 0, 0.005], atol=1e-12)  # standoff
    R = leg.frames[:, :3, :3]
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_projection_pulls_points_onto_the_surface():
    pts = np.array([[-0.1, 0.0, 0.003], [0.1, 0.0, 0.003]])  # 3 mm above the plane
    leg = build_legs(_poly(pts), _plane(), np.eye(4), Process())[0]
    assert np.allclose(leg.surface[:, 2], 0.0, atol=1e-9)


def test_cylinder_normals_are_radial():
    r = 0.3
    ang = np.linspace(np.radians(30), np.radians(150), 25)
    pts = np.stack([r * np.cos(ang), np.zeros_like(ang), r * np.sin(ang)], 1)
    leg = build_legs(_poly(pts), _cylinder(r), np.eye(4), Process(spacing_mm=5, normal_smoothing_mm=8))[0]
    radial = leg.surface / np.linalg.norm(leg.surface, axis=1, keepdims=True)
    err = np.degrees(np.arccos(np.clip(np.sum(leg.normal * radial, 1), -1, 1)))
    assert err.max() < 1.0, err.max()  # 256-facet cylinder: facets are 0.7 deg apart
    # x is the tangent of the arc: perpendicular to the radius and to the cylinder axis (y)
    assert np.abs(np.sum(leg.frames[:, :3, 0] * radial, 1)).max() < 0.02
    assert np.abs(leg.frames[:, 1, 0]).max() < 1e-3


def test_csv_normals_are_used_and_rotated_with_the_body():
    pts = np.array([[-0.1, 0, 0], [0.1, 0, 0]])
    n = np.array([[0, 0.6, 0.8], [0, 0.6, 0.8]])
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1])[:3, :3]
    body = _plane()
    body.apply_transform(T)
    leg = build_legs(_poly(pts, n), body, T, Process())[0]
    assert np.allclose(leg.normal, [-0.6, 0, 0.8], atol=1e-9)


def test_tilt_rotates_about_the_lateral_axis():
    pts = np.array([[-0.1, 0, 0], [0.1, 0, 0]])
    leg = build_legs(_poly(pts), _plane(), np.eye(4), Process(tilt_deg=10))[0]
    z = leg.frames[0, :3, 2]
    assert np.degrees(np.arccos(-z[2])) == pytest.approx(10, abs=1e-9)
    assert z[1] == pytest.approx(0, abs=1e-12)


def test_sharp_corner_splits_and_rounded_corner_does_not():
    sharp = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]])
    assert split_corners(sharp, 45) == [(0, 1), (1, 2)]
    a = np.linspace(0, np.pi / 2, 20)
    rounded = np.stack([0.05 * np.sin(a), 0.05 * (1 - np.cos(a)), 0 * a], 1)
    assert split_corners(rounded, 45) == [(0, 19)]
    legs = build_legs(_poly(sharp), _plane(), np.eye(4), Process(corner_strategy="split"))
    assert [leg.id for leg in legs] == ["s.1", "s.2"]
    assert all(leg.length == pytest.approx(0.1) for leg in legs)


def test_blended_corner_stays_one_leg_on_an_arc_of_the_corner_radius():
    sharp = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]])
    r = 0.004
    p, u, arcs = round_corners(sharp, 45, r, 135, 0.0005)
    centre = np.array([0.1 - r, r, 0.0])
    arc = np.abs(np.linalg.norm(p - centre, axis=1) - r) < 1e-12
    assert arc.sum() >= np.pi / 2 * r / 0.0005  # the arc, sampled every <= step
    assert np.all(np.diff(u) > 0) and u[0] == 0 and u[-1] == pytest.approx(0.2)
    assert arcs == [(pytest.approx(0.1 - r), pytest.approx(0.1 - r + np.pi / 2 * r))]
    # the arc's middle cuts the corner by r (1/cos 45 deg - 1)
    cut = np.linalg.norm(sharp[1] - centre) - r
    assert cut == pytest.approx(r * (np.sqrt(2) - 1))
    assert cut <= np.min(np.linalg.norm(p - sharp[1], axis=1)) < cut + 5e-5
    legs = build_legs(_poly(sharp), _plane(), np.eye(4), Process(spacing_mm=1, corner_radius_mm=4))
    assert [leg.id for leg in legs] == ["s"]
    leg = legs[0]
    assert leg.length == pytest.approx(0.2 - 2 * r + np.pi / 2 * r, abs=2e-4)
    # the tangent turns on the arc; the frame's x turns over ~CORNER_TURN_M around it
    turn = np.degrees(np.arccos(np.clip(np.sum(leg.tangent[1:] * leg.tangent[:-1], axis=1), -1, 1)))
    assert turn.max() > 10 and np.sum(turn) == pytest.approx(90, abs=1)
    x = leg.frames[:, :3, 0]
    xturn = np.degrees(np.arccos(np.clip(np.sum(x[1:] * x[:-1], axis=1), -1, 1)))
    assert xturn.max() < 2.5 and np.sum(xturn) == pytest.approx(90, abs=1)
    far = np.abs(leg.s - 0.1) > 0.07
    assert np.allclose(x[far], leg.tangent[far], atol=1e-9)  # away from the corner: x is the tangent
    np.testing.assert_allclose(leg.frames[:, :3, 2], [[0, 0, -1]] * len(leg.s), atol=1e-9)  # the nozzle axis unchanged
    # a short segment shrinks the radius instead of overrunning it; a hairpin still splits
    short = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.004, 0]])
    p, _, _ = round_corners(short, 45, r, 135, 0.0005)
    assert np.max(np.linalg.norm(p[1:] - p[:-1], axis=1)) < 0.1 and p[-1].tolist() == short[-1].tolist()
    hairpin = np.array([[0, 0, 0], [0.1, 0, 0], [0.0, 0.01, 0]])
    assert len(build_legs(_poly(hairpin), _plane(), np.eye(4), Process())) == 2


def test_hem_step_normal_points_out_of_the_material():
    """A seam at the foot of a 2.4 mm step: the smoothed normal stays on the open side
    (the back of the sheet and the step top do not cancel it)."""
    plate = trimesh.creation.box(extents=[0.4, 0.4, 0.0008])
    plate.apply_translation([0, 0, -0.0004])
    step = trimesh.creation.box(extents=[0.4, 0.012, 0.0024])
    step.apply_translation([0, -0.006 - 0.001, 0.0012])  # wall at y = -1 mm
    body = trimesh.util.concatenate([plate, step])
    pts = np.array([[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    leg = build_legs(_poly(pts), body, np.eye(4), Process(normal_smoothing_mm=8))[0]
    assert np.all(leg.normal[:, 2] > 0.9)
    assert np.all(leg.normal[:, 1] >= -1e-9)  # leans away from the wall, never into it


def test_seam_csv_ids_speeds_and_comments(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("# two seams\nx,y,z,seam,speed\n0,0,0,a,100\n\n10,0,0,a,120\n0,5,0,b,80\n0,15,0,b,80\n")
    seams = load_seams(p)
    assert [s.id for s in seams] == ["a", "b"]
    assert seams[0].lines == (3, 5)
    assert np.allclose(seams[0].points[1], [0.01, 0, 0])
    assert np.allclose(seams[0].speeds, [0.1, 0.12])
