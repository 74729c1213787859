"""Samplers and force closure on shapes with analytic answers (a box, a sphere, tilted contacts)."""

import numpy as np
import pytest

from graspfactory.factory.core.payloads import NEVER_MU, Sampler
from graspfactory.factory.testing.labelers import box_asset, make_state, pose, sphere_asset
from graspfactory.labelers.collision import finger_contacts
from graspfactory.labelers.oracles import min_mu_loop, wrench_closure_check
from graspfactory.labelers.quality import force_closure, min_friction, min_mu_over_list
from graspfactory.labelers.samplers import (
    antipodal_pairs,
    fibonacci_views,
    graspnet_frames,
    sample_antipodal,
    sample_grid,
    sample_surface_normal,
    widest_run_middle,
)
from graspfactory.labelers.scene import SceneGeometry

EXTENTS = (0.045, 0.03, 0.06)


@pytest.fixture(scope="module")
def box_geom():
    box = box_asset(EXTENTS)
    return SceneGeometry(make_state([(box, pose([0.15, 0.15, 0.1]))]))  # floating: no table contact


def test_box_antipodal_pairs_span_opposite_faces_with_the_box_width(box_geom, franka):
    rng = np.random.default_rng(0)
    p, n, _ = box_geom.sample_surface(3000, rng)
    keep, p2, n2, w = antipodal_pairs(p, n, box_geom.cast, rng, mu=0.01, max_width=0.08)
    assert len(keep) > 1000  # every face has an opposite face within 8 cm
    assert np.allclose(np.sum(n[keep] * n2, axis=1), -1.0, atol=1e-9)  # opposite faces
    axis = np.argmax(np.abs(n[keep]), axis=1)
    assert np.allclose(w, np.asarray(EXTENTS)[axis], rtol=1e-3)
    # as grasps: the fingers close on the box and the contact-derived width is the box size along x
    c = sample_antipodal(p, n, rng, cast=box_geom.cast, n_pairs=100, mu=0.01, rolls=2, depth=(0.01, 0.01),
                         tip_offset=franka.tip_offset, max_width=franka.max_opening)
    assert len(c) == 200 and c.sampler == Sampler.ANTIPODAL
    fc = finger_contacts(box_geom, franka, c.position, c.R)
    assert fc.valid.all()
    expected = np.asarray(EXTENTS)[np.argmax(np.abs(c.R[:, :, 0]), axis=1)]
    assert np.allclose(fc.width, expected, atol=5e-4)  # pads tilted by <= atan(0.01) touch at a corner
    assert np.all(min_friction(fc.points, fc.normals) < 0.1)  # contact patches of slightly tilted pads
    assert np.all(min_mu_over_list(min_friction(fc.points, fc.normals), (0.2, 0.4)) == np.float32(0.2))


def test_pair_across_an_edge_is_rejected():
    h = 0.02
    pts = np.array([[[0.0, 0.0, h], [h, 0.0, 0.0]]])  # top face and side face of a cube
    nrm = np.array([[[0.0, 0, 1], [1.0, 0, 0]]])
    assert min_friction(pts, nrm)[0] == pytest.approx(1.0)  # 45° to both normals
    assert not force_closure(pts, nrm, 0.8)[0]
    # past the list's end μ* itself is stored (a number where force closure exists), GraspNet's −1 on request
    assert min_mu_over_list(min_friction(pts, nrm), (0.2, 0.4, 0.6, 0.8))[0] == pytest.approx(1.0, abs=1e-6)
    assert min_mu_over_list(min_friction(pts, nrm), (0.2, 0.4, 0.6, 0.8), beyond=False)[0] == NEVER_MU
    assert not wrench_closure_check(pts[0], nrm[0], 0.8)
    # and the sampler never returns such a pair: from a point near an edge, rays leaving through an
    # adjacent face fail the cone test
    rng = np.random.default_rng(1)
    geom = SceneGeometry(make_state([(box_asset((0.04, 0.04, 0.04)), pose([0.15, 0.15, 0.1]))]))
    p = np.tile([[0.15, 0.15 + 0.0199, 0.12]], (500, 1))  # on the top face, 0.1 mm from the +y edge
    keep, p2, n2, _ = antipodal_pairs(p, np.tile([[0, 0, 1.0]], (500, 1)), geom.cast, rng, mu=0.6, max_width=0.08)
    assert len(keep) > 0 and np.allclose(n2, [0, 0, -1])


@pytest.mark.parametrize("theta_deg", [0.0, 5.0, 11.3, 20.0, 35.0, 50.0])
def test_min_mu_equals_tan_theta(theta_deg):
    th = np.radians(theta_deg)
    pts = np.array([[[-0.02, 0, 0], [0.02, 0, 0]]])
    # outward normals at angle θ to the closing line (tilted in different planes on the two sides)
    nrm = np.array([[[-np.cos(th), np.sin(th), 0], [np.cos(th), 0, np.sin(th)]]])
    mu = min_friction(pts, nrm)[0]
    assert mu == pytest.approx(np.tan(th), abs=1e-9)
    fine = np.round(np.arange(0.01, 2.0, 0.01), 2)
    assert min_mu_over_list(np.array([mu]), fine)[0] == pytest.approx(fine[np.searchsorted(fine, np.tan(th) - 1e-6)])
    assert min_mu_loop(pts, nrm, tuple(fine))[0] == min_mu_over_list(np.array([mu]), fine)[0]
    # the wrench-space definition agrees away from the boundary
    if theta_deg > 0:
        assert wrench_closure_check(pts[0], nrm[0], np.tan(th) * 1.15 + 1e-3)
        assert not wrench_closure_check(pts[0], nrm[0], np.tan(th) * 0.85)


def test_vectorised_force_closure_matches_the_loop():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(500, 2, 3)) * 0.02
    nrm = rng.normal(size=(500, 2, 3))
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    mus = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
    assert np.array_equal(min_mu_over_list(min_friction(pts, nrm), mus), min_mu_loop(pts, nrm, mus))


def test_sphere_diametral_grasps_hold_for_any_mu(franka):
    rng = np.random.default_rng(2)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = 0.02
    pts = np.stack([-r * u, r * u], axis=1)
    assert np.all(force_closure(pts, pts / r, 1e-4))  # analytic sphere: μ* = 0
    # on the meshed sphere, grasps through its centre from random directions: contacts on both sides, tiny μ*
    s = sphere_asset(r)
    geom = SceneGeometry(make_state([(s, pose([0.15, 0.15, 0.1]))]))
    z = rng.normal(size=(200, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(z, rng.normal(size=(200, 3)))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R = np.stack([x, np.cross(z, x), z], axis=-1)
    pos = np.array([0.15, 0.15, 0.1]) - (franka.tip_offset - franka.finger_length / 2) * z  # pads on the equator
    fc = finger_contacts(geom, franka, pos, R)
    assert fc.valid.all()
    assert np.allclose(fc.width, 2 * r, atol=1.5e-3)
    assert np.all(min_friction(fc.points, fc.normals) < 0.15)  # facets of the icosphere tilt the normals a few °
    assert np.all(min_mu_over_list(min_friction(fc.points, fc.normals), (0.2, 0.4)) == np.float32(0.2))


def test_surface_normal_sampler_is_vgn_like(franka):
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.1, size=(50, 3))
    nrm = np.tile([[0, 0, 1.0]], (50, 1))
    c = sample_surface_normal(pts, nrm, rng, n_points=10, yaws=6, tip_offset=franka.tip_offset)
    assert len(c) == 60 and np.array_equal(c.yaw_index[:6], np.arange(6))
    assert np.allclose(c.R[:, :, 2], [0, 0, -1])  # approach = inward normal
    assert np.allclose(np.einsum("nij,nik->njk", c.R, c.R), np.eye(3), atol=1e-9)
    # yaw 0 and yaw π are the symmetric twins (VGN tries both)
    assert np.allclose(c.R[5][:, 0], -c.R[0][:, 0])
    tip = c.position + franka.tip_offset * c.R[:, :, 2]
    depth = pts[c.point_index][:, 2] - tip[:, 2]
    assert np.all((depth >= -0.005 - 1e-12) & (depth <= 0.055 + 1e-12))
    # points whose normal faces down are never used
    c2 = sample_surface_normal(pts, -nrm, rng, n_points=10)
    assert len(c2) == 0
    # seeded: same rng state, same candidates
    a = sample_surface_normal(pts, nrm, np.random.default_rng(5), n_points=10)
    b = sample_surface_normal(pts, nrm, np.random.default_rng(5), n_points=10)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.R, b.R)


def test_grid_sampler_views_angles_depths():
    v = fibonacci_views(300)
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0) and abs(v[:, 2].mean()) < 1e-9
    R = graspnet_frames(v[:5], np.arange(12) * np.pi / 12)
    assert R.shape == (60, 3, 3) and np.allclose(R[:12, :, 2], -v[0])
    pts = np.array([[0.1, 0.1, 0.05], [0.2, 0.1, 0.05]])
    c = sample_grid(pts, None, np.random.default_rng(0), point_index=np.array([0, 1]), views=10, angles=4,
                    depths=(0.01, 0.02, 0.03), tip_offset=0.0)
    assert len(c) == 2 * 10 * 4 * 3 and c.sampler == Sampler.GRID
    tip_dist = np.linalg.norm(c.position - pts[c.point_index], axis=1)
    assert np.allclose(np.unique(np.round(tip_dist, 9)), [0.01, 0.02, 0.03])


def test_widest_run_rule():
    assert widest_run_middle(np.array([0, 1, 1, 1, 0, 1], bool)) == 2
    assert widest_run_middle(np.array([1, 1, 0, 0, 0, 0], bool)) == 0
    assert widest_run_middle(np.array([0, 0, 0], bool)) == -1
    assert widest_run_middle(np.array([1, 0, 1, 1, 1, 1], bool)) == 3
