"""The debug-splits image: the kernel against its numpy twin, outlines only on pieces wide
enough to show them."""
import numpy as np
from hypothesis import given, settings, strategies as st

from gouraud.debug_view import OUTLINE_MIN_PIXELS, split_debug_image
from tests import naive_debug_view

# float32 products against the float64 twin: a few float32 ulps of values <= 1.
DEBUG_IMAGE_ATOL = 1e-6


def random_case(rng, h, w, n_pieces, background_share):
    piece_id = rng.integers(0, n_pieces, (h, w)).astype(np.int32)
    piece_id[rng.random((h, w)) < background_share] = -1
    face_class = rng.choice([0, 2, 3, 4, 5], n_pieces).astype(np.int8)
    face_depth = rng.integers(0, 6, n_pieces).astype(np.int8)
    shaded = (rng.random((h, w, 3)) * 1.5).astype(np.float32)   # some values above 1
    return piece_id, face_class, face_depth, shaded


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 2**32 - 1), h=st.integers(1, 40), w=st.integers(1, 40),
       n_pieces=st.integers(1, 30), background_share=st.sampled_from([0.0, 0.3, 1.0]),
       blocky=st.booleans())
def test_matches_numpy_twin(seed, h, w, n_pieces, background_share, blocky):
    rng = np.random.default_rng(seed)
    piece_id, face_class, face_depth, shaded = random_case(rng, h, w, n_pieces,
                                                           background_share)
    if blocky:  # large pieces (8x8 blocks and more), so outlines appear
        piece_id = np.kron(piece_id[: (h + 7) // 8, : (w + 7) // 8],
                           np.ones((8, 8), np.int32))[:h, :w].copy()
    background = (0.1, 0.2, 0.3)
    got = split_debug_image(piece_id, face_class, face_depth, shaded, background)
    want = naive_debug_view.split_debug_image(piece_id, face_class, face_depth, shaded,
                                              background)
    assert got.dtype == np.float32 and got.shape == (h, w, 3)
    np.testing.assert_allclose(got, want, atol=DEBUG_IMAGE_ATOL)


def test_outlines_only_on_wide_pieces():
    # Left half: one large piece; right half: a checkerboard of one-pixel pieces (a dense mesh).
    h, w = 32, 64
    piece_id = np.zeros((h, w), np.int32)
    small = 1 + np.arange(h * 32).reshape(h, 32)
    piece_id[:, 32:] = small
    n = int(small.max()) + 1
    face_class = np.full(n, 2, np.int8)
    face_depth = np.ones(n, np.int8)
    shaded = np.ones((h, w, 3), np.float32)
    img = split_debug_image(piece_id, face_class, face_depth, shaded, (0, 0, 0))
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    # The one-pixel pieces: no outline, all one brightness.
    assert np.ptp(lum[:, 33:]) < 1e-6
    # The large piece is outlined where it meets the small ones (its column 31), not inside.
    assert lum[5, 31] < 0.5 * lum[5, 10]
    assert np.ptp(lum[:, :31]) < 1e-6
    assert OUTLINE_MIN_PIXELS > 1
