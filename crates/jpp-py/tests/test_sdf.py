"""jpp.Sdf against a brute-force signed distance transform."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import jpp

H = 0.01
BOUNDS = ([0.0, 0.0, 0.0], [0.12, 0.10, 0.08])


def random_cloud(rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = np.array(BOUNDS[0]), np.array(BOUNDS[1])
    return np.asarray(lo + (hi - lo) * rng.random((n, 3)))


def centres(sdf: jpp.Sdf) -> np.ndarray:
    """Every voxel centre, in C order, from the grid's corner and size."""
    nx, ny, nz = sdf.dims
    idx = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(np.array(sdf.min) + (idx + 0.5) * sdf.voxel_size)


def brute_force(points: np.ndarray, sdf: jpp.Sdf) -> np.ndarray:
    """The documented convention, by brute force: a free voxel holds the
    distance from its centre to the nearest occupied voxel centre, an occupied
    one minus the distance to the nearest free voxel centre, clamped to ±T."""
    dims = np.array(sdf.dims)
    c = centres(sdf)
    v = np.floor((points - np.array(sdf.min)) / sdf.voxel_size).astype(int)
    v = v[np.all((v >= 0) & (v < dims), axis=1)]
    occupied = np.zeros(dims, dtype=bool)
    occupied[v[:, 0], v[:, 1], v[:, 2]] = True
    occ = occupied.reshape(-1)
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
    t = sdf.truncation
    out = np.full(len(c), t)
    if occ.any():
        out[~occ] = np.minimum(d[~occ][:, occ].min(axis=1), t)
    if (~occ).any():
        out[occ] = -np.minimum(d[occ][:, ~occ].min(axis=1), t)
    else:
        out[occ] = -t
    return out.reshape(tuple(dims))


def test_matches_brute_force_at_voxel_centres() -> None:
    rng = np.random.default_rng(1)
    pts = random_cloud(rng, 40)
    sdf = jpp.Sdf.from_cloud(pts, H, BOUNDS, truncation=0.05)
    assert sdf.dims == [12, 10, 8]
    assert np.allclose(sdf.voxel_center(3, 2, 1), np.array(BOUNDS[0]) + (np.array([3, 2, 1]) + 0.5) * H)
    for bad in [(-1, 0, 0), (12, 0, 0), (0, 0, 2**70)]:
        with pytest.raises(jpp.InvalidInputError, match="outside the grid"):
            sdf.voxel_center(*bad)
        with pytest.raises(jpp.InvalidInputError, match="outside the grid"):
            sdf.is_occupied(*bad)
    expected = brute_force(pts, sdf)
    assert np.abs(sdf.distances() - expected).max() < 1e-6
    d, g = sdf.query(centres(sdf))
    assert d.shape == (sdf.dims[0] * sdf.dims[1] * sdf.dims[2],) and g.shape == (len(d), 3)
    assert np.abs(d - expected.reshape(-1)).max() < 1e-6
    assert sdf.occupied_voxels == int((expected < 0).sum())
    assert sdf.last_update["used"] == 40


def test_gradient_points_along_the_distance() -> None:
    # One occupied voxel: away from it the field is the distance to its
    # centre, so the gradient is the unit vector from it (to O(h)).
    sdf = jpp.Sdf.from_cloud([[0.055, 0.055, 0.045]], H, BOUNDS, truncation=0.2)
    rng = np.random.default_rng(2)
    q = np.array([0.055, 0.055, 0.045]) + rng.normal(size=(50, 3)) * 0.03
    q = q[np.all((q > 0.005) & (q < np.array(BOUNDS[1]) - 0.005), axis=1)]
    r = np.linalg.norm(q - [0.055, 0.055, 0.045], axis=1)
    q = q[r > 0.025]
    d, g = sdf.query(q)
    u = (q - [0.055, 0.055, 0.045]) / np.linalg.norm(q - [0.055, 0.055, 0.045], axis=1)[:, None]
    assert len(q) > 10
    assert np.abs(d - np.linalg.norm(q - [0.055, 0.055, 0.045], axis=1)).max() < 0.5 * H
    # Central differences of a cone's distances shorten the gradient near its apex: compare directions.
    cos = np.sum(g * u, axis=1) / np.linalg.norm(g, axis=1)
    assert (cos > 0.99).all(), cos.min()
    assert (np.linalg.norm(g, axis=1) > 0.9).all()
    # …and against central differences of the distance itself.
    e = 1e-4
    fd = np.stack([(sdf.query(q + e * k)[0] - sdf.query(q - e * k)[0]) / (2 * e) for k in np.eye(3)], axis=1)
    assert np.abs(fd - g).max() < 0.2


def test_the_slope_gradient_is_the_derivative_of_the_distance() -> None:
    # A field from a few points; queries inside voxel cells (not on a face,
    # where the slope jumps): central differences of the distance give it.
    rng = np.random.default_rng(4)
    sdf = jpp.Sdf.from_cloud(random_cloud(rng, 20), H, BOUNDS, truncation=0.05)
    lo, hi = np.array(BOUNDS[0]) + H, np.array(BOUNDS[1]) - H
    q = lo + rng.random((200, 3)) * (hi - lo)
    frac = (q - np.array(BOUNDS[0])) / H - 0.5
    frac -= np.floor(frac)
    q = q[np.all((frac > 0.01) & (frac < 0.99), axis=1)]
    d, g = sdf.query(q, gradient="slope")
    assert np.abs(d - sdf.query(q)[0]).max() < 1e-6
    e = 1e-7
    fd = np.stack(
        [(sdf.query(q + e * k, gradient="slope")[0] - sdf.query(q - e * k, gradient="slope")[0]) / (2 * e) for k in np.eye(3)],
        axis=1,
    )
    assert len(q) > 100 and (np.abs(g).sum(axis=1) > 0).sum() > 20
    assert np.abs(fd - g).max() < 1e-5
    with pytest.raises(jpp.InvalidInputError, match="unknown gradient .exact."):
        sdf.query(q, gradient="exact")  # type: ignore[arg-type]


def test_add_and_remove_are_exact_inverses() -> None:
    rng = np.random.default_rng(3)
    a, b = random_cloud(rng, 30), random_cloud(rng, 10)
    sdf = jpp.Sdf.from_cloud(a, H, BOUNDS, truncation=0.05, fill="support", table_z=0.0)
    both = jpp.Sdf.from_cloud(np.vstack([a, b]), H, BOUNDS, truncation=0.05, fill="support", table_z=0.0)
    only_a = sdf.distances()
    update = sdf.add(b)
    assert update["used"] == 10 and update["flipped"] > 0
    assert np.array_equal(sdf.distances(), both.distances())
    sdf.remove(b)
    assert np.array_equal(sdf.distances(), only_a)
    # Removing what was never added is an error and changes nothing.
    with pytest.raises(jpp.JppError, match="cannot remove"):
        sdf.remove(random_cloud(rng, 5) + 0.001)
    assert np.array_equal(sdf.distances(), only_a)


def test_tabletop_is_the_occlusion_fill_with_the_columns_under_it() -> None:
    # A wall of points seen from -x and above: behind it and down to the table.
    wall = np.array([[0.03, 0.005 + 0.01 * j, 0.05 + 0.005 * k] for j in range(8) for k in range(6)])
    camera, table_z = (-0.5, 0.04, 0.6), 0.0
    occlusion = jpp.Sdf.from_cloud(wall, H, BOUNDS, fill="occlusion", camera=camera, thickness=0.03)
    tabletop = jpp.Sdf.from_cloud(wall, H, BOUNDS, fill="tabletop", camera=camera, thickness=0.03, table_z=table_z)
    support = jpp.Sdf.from_cloud(wall, H, BOUNDS, fill="support", table_z=table_z)
    assert tabletop.fill == "tabletop"
    nx, ny, nz = tabletop.distances().shape
    occ = {name: {(i, j, k) for i in range(nx) for j in range(ny) for k in range(nz) if s.is_occupied(i, j, k)}
           for name, s in (("occlusion", occlusion), ("tabletop", tabletop), ("support", support))}
    # Every occlusion voxel, and every voxel under one down to the table's, and nothing else.
    want = {(i, j, kk) for (i, j, k) in occ["occlusion"] for kk in range(0, k + 1)}
    assert occ["tabletop"] == want
    assert occ["support"] < occ["tabletop"], "the wall's own columns are in it, and more behind"


def test_bad_input_is_named() -> None:
    with pytest.raises(jpp.InvalidInputError, match=r"shape \(N, 3\), got \(4,\)"):
        jpp.Sdf.from_cloud([1.0, 2.0, 3.0, 4.0], H, BOUNDS)
    with pytest.raises(jpp.InvalidInputError, match="point 1 is not finite"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01], [np.nan, 0.0, 0.0]], H, BOUNDS)
    with pytest.raises(jpp.InvalidInputError, match="voxel size"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], -1.0, BOUNDS)
    with pytest.raises(jpp.InvalidInputError, match="needs camera"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], H, BOUNDS, fill="occlusion")
    with pytest.raises(jpp.InvalidInputError, match="fill='tabletop' needs table_z"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], H, BOUNDS, fill="tabletop", camera=(0.0, 0.0, 1.0))
    with pytest.raises(jpp.InvalidInputError, match="unknown fill"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], H, BOUNDS, fill="solid")
    # A grid over the byte budget is refused before it is allocated: 10 m at 1 cm is 1e9 voxels (28 GB).
    with pytest.raises(jpp.InvalidInputError, match=r"\[1000, 1000, 1000\] voxels \(1000000000\) is over max_voxels"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], 0.01, ((0, 0, 0), (10, 10, 10)))
    with pytest.raises(jpp.InvalidInputError, match="over max_voxels"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], H, BOUNDS, max_voxels=10)
    with pytest.raises(jpp.InvalidInputError, match="max_voxels must be a whole number"):
        jpp.Sdf.from_cloud([[0.01, 0.01, 0.01]], H, BOUNDS, max_voxels=-1)
    # An argument the fill does not use is named in a warning, and the field is the fill's own.
    plain = jpp.Sdf.from_cloud([[0.05, 0.05, 0.05]], H, BOUNDS)
    with pytest.warns(UserWarning) as caught:
        ignored = jpp.Sdf.from_cloud([[0.05, 0.05, 0.05]], H, BOUNDS, camera=(0, 0, 1), thickness=0.05, table_z=0.0)
    assert [str(w.message).split(" ")[0] for w in caught] == ["camera", "thickness", "table_z"]
    np.testing.assert_array_equal(ignored.distances(), plain.distances())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jpp.Sdf.from_cloud([[0.05, 0.05, 0.05]], H, BOUNDS, fill="tabletop", camera=(0, 0, 1), thickness=0.05, table_z=0.0)
    # A depth camera's missing returns can be dropped instead, and are counted.
    sdf = jpp.Sdf.from_cloud([[0.01, 0.01, 0.01], [np.nan, 0.0, 0.0], [5.0, 5.0, 5.0]], H, BOUNDS, drop_non_finite=True)
    assert sdf.last_update == {**sdf.last_update, "used": 1, "non_finite": 1, "outside": 1}


def test_every_array_layout_gives_the_same_field() -> None:
    # C-contiguous float64 is read in place; strided, float32 and lists are converted.
    rng = np.random.default_rng(5)
    wide = rng.random((60, 6)) * 0.08
    strided = wide[:, ::2]
    assert not strided.flags["C_CONTIGUOUS"]
    ref = jpp.Sdf.from_cloud(np.ascontiguousarray(strided), H, BOUNDS)
    for cloud in (strided, strided.tolist(), np.asfortranarray(strided)):
        assert np.array_equal(jpp.Sdf.from_cloud(cloud, H, BOUNDS).distances(), ref.distances())
    q = rng.random((10, 6))[:, 1::2] * 0.1
    assert np.array_equal(ref.query(q)[0], ref.query(np.ascontiguousarray(q))[0])
