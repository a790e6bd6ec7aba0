"""The lighting kernel against the numpy twin, and its guarded cases."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gouraud.jit import njit
from gouraud.kernels.lighting import (SQUARING_MAX_EXPONENT, TERMS_ALL, make_lights,
                                      make_materials, shade_vertices, specular_power,
                                      specular_power_squaring)
from tests import naive
from tests.tolerances import FLOAT64_ATOL, LIGHTING_ATOL, LIGHTING_RTOL


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.0, 1.0, 7.5, 64.0, 1000.0]),
       st.integers(0, 3))
def test_vertex_lighting_matches_twin(seed, shininess, n_lights):
    rng = np.random.default_rng(seed)
    n = 200
    p = rng.normal(size=(n, 3))
    nrm = unit(rng.normal(size=(n, 3)))
    mat = dict(albedo=rng.uniform(0, 1, 3), ka=0.3, kd=0.8, ks=0.5, shininess=shininess,
               specular_color=rng.uniform(0, 1, 3), two_sided=False)
    dirs = unit(rng.normal(size=(n_lights, 3)))
    rad = rng.uniform(0, 2, size=(n_lights, 3))
    lights = make_lights([dict(kind="directional", vector=-d, radiance=r)
                          for d, r in zip(dirs, rad)])
    ambient = rng.uniform(0, 0.2, 3)
    eye = np.array([0.3, -0.2, 9.0])
    materials = make_materials([mat])
    out = np.empty((n, 3))
    shade_vertices(p, nrm, np.zeros(n, np.int32), materials, lights, ambient, eye, TERMS_ALL,
                   False, out)
    ref = naive.blinn_phong(p, nrm, 0, materials, lights, ambient, eye)
    np.testing.assert_allclose(out, ref, rtol=LIGHTING_RTOL, atol=LIGHTING_ATOL)
    # The flipped side is the twin with negated normals.
    shade_vertices(p, nrm, np.zeros(n, np.int32), materials, lights, ambient, eye, TERMS_ALL,
                   True, out)
    ref = naive.blinn_phong(p, -nrm, 0, materials, lights, ambient, eye)
    np.testing.assert_allclose(out, ref, rtol=LIGHTING_RTOL, atol=LIGHTING_ATOL)


def test_specular_power_guards():
    assert specular_power(0.3, 0.0) == 1.0        # 0^0 convention: n = 0 means constant
    assert specular_power(-0.5, 3.0) == 0.0       # facing away
    assert specular_power(1.0 + 1e-15, 1e6) == 1.0  # rounding above 1 is clamped, not amplified
    assert specular_power(0.0, 0.0) == 1.0
    assert np.isfinite(specular_power(1e-300, 1e6))


@njit
def _squared_powers(c, n, out):
    for i in range(c.shape[0]):
        out[i] = specular_power_squaring(c[i], n[i])


def _power_twin(c, n):
    """numpy's float64 power with specular_power's conventions (clamped cosine, 0^0 = 1)."""
    return np.where(n == 0.0, 1.0, np.power(np.clip(c, 0.0, 1.0), n))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_specular_power_squaring_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    m = 500
    # Whole exponents (the squaring path, up to and past its limit) and fractional ones (pow);
    # cosines across [-0.5, 1 + 1e-12], crowded near 1 where highlights are, and tiny ones.
    n = np.concatenate([rng.integers(0, SQUARING_MAX_EXPONENT + 2, m).astype(np.float64),
                        rng.uniform(0.0, 2000.0, m), [0.0, 1.0, 1024.0, 1025.0, 1e6]])
    c = np.concatenate([rng.uniform(-0.5, 1.0, m), 1.0 - rng.exponential(1e-3, m),
                        [0.0, 1.0, 1.0 + 1e-12, 1e-300, 0.5]])
    got = np.empty_like(c)
    _squared_powers(c, n, got)
    ref = _power_twin(c, n)
    assert np.isfinite(got).all()
    # A whole exponent k takes <= 2 log2(k) roundings: a few ulps, far inside the split's use.
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-300)
    assert (got[(c <= 0.0) & (n > 0.0)] == 0.0).all()
    assert (got[n == 0.0] == 1.0).all()


def _shade_one(materials, lights, ambient, eye):
    """shade_vertices at one vertex at the origin with normal +z: its RGB."""
    out = np.empty((1, 3))
    shade_vertices(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.zeros(1, np.int32),
                   materials, lights, np.asarray(ambient, np.float64),
                   np.asarray(eye, np.float64), TERMS_ALL, False, out)
    return tuple(out[0])


def test_point_light_at_the_surface_point_is_finite():
    mat = make_materials([dict(albedo=(1, 1, 1), ka=0.1, kd=1, ks=1, shininess=10,
                               specular_color=(1, 1, 1), two_sided=False)])
    lights = make_lights([dict(kind="point", vector=(0, 0, 0), radiance=(1, 1, 1))])
    rgb = _shade_one(mat, lights, np.ones(3), np.zeros(3))  # the eye sits there too
    assert np.isfinite(rgb).all() and rgb == pytest.approx((0.1, 0.1, 0.1))


def test_no_lights_is_ambient_only():
    mat = make_materials([dict(albedo=(0.5, 0.25, 1), ka=0.4, kd=1, ks=1, shininess=10,
                               specular_color=(1, 1, 1), two_sided=False)])
    rgb = _shade_one(mat, make_lights([]), (1.0, 2.0, 0.5), (0, 0, 5.0))
    assert rgb == pytest.approx((0.2, 0.2, 0.2))


def test_oriented_face_normals_match_numpy(rng):
    from gouraud.geometry.mesh import face_normals
    from gouraud.kernels.lighting import oriented_face_normals

    pos = rng.normal(size=(60, 3))
    faces = rng.integers(0, 60, size=(200, 3)).astype(np.int32)
    faces[0] = [3, 3, 5]  # zero area
    vn = unit(rng.normal(size=(60, 3)))
    out = np.empty((200, 3))
    oriented_face_normals(pos, vn, faces, out)
    ref = face_normals(pos, faces)
    flip = np.einsum("ij,ij->i", ref, vn[faces].sum(axis=1)) < 0
    ref[flip] *= -1
    np.testing.assert_allclose(out, ref, atol=FLOAT64_ATOL)
    assert (out[0] == 0).all()


def test_specular_cutoffs_match_their_definition():
    # Per material: the cosine c with max(ks * spec * radiance) * c^n = SPECULAR_FLOOR (a
    # numpy statement of the definition), -inf for n = 0, 2 where even c = 1 stays below it.
    from gouraud.kernels.lighting import (LIGHT_RADIANCE, MAT_KS, MAT_SHININESS, MAT_SPECULAR,
                                          SPECULAR_FLOOR, specular_cutoffs)

    rng = np.random.default_rng(7)
    for n_mat, n_light in ((1, 1), (5, 3), (4, 0), (3, 8)):
        mat = rng.random((n_mat, 11))
        mat[:, MAT_SHININESS] = rng.choice([0.0, 1.0, 64.0, 400.0], n_mat)
        mat[0, MAT_KS] = 1e-9  # a term never visible
        light = rng.random((n_light, 7))
        peak = (mat[:, MAT_KS] * mat[:, MAT_SPECULAR:MAT_SPECULAR + 3].max(axis=1)
                * (light[:, LIGHT_RADIANCE:LIGHT_RADIANCE + 3].max() if n_light else 0.0))
        with np.errstate(divide="ignore"):
            want = np.where(peak <= SPECULAR_FLOOR, 2.0,
                            (SPECULAR_FLOOR / peak) ** (1.0 / mat[:, MAT_SHININESS]))
        want[mat[:, MAT_SHININESS] == 0.0] = -np.inf
        np.testing.assert_array_equal(specular_cutoffs(mat, light), want)
