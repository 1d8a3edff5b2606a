"""Point validation (as_contours), point files (load_points), Frame and outward normals."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import AbffError, InputError, PointsFileError, load_points
from abff_vtk.points import Frame, as_contours, outward_normals, signed_area


def test_ordered_circle_is_accepted(make_circle):
    pts = make_circle(120)
    contours = as_contours(pts)
    assert len(contours) == 1
    assert contours[0].dtype == np.float64 and contours[0].shape == (120, 2)
    np.testing.assert_array_equal(contours[0], pts)


def test_integer_and_list_input_become_float64():
    square = [[0, 0], [4, 0], [4, 4], [0, 4]]
    (c,) = as_contours(square)
    assert c.dtype == np.float64
    np.testing.assert_array_equal(c, np.array(square, dtype=float))


def test_repeated_closing_and_consecutive_points_are_dropped(make_circle):
    pts = make_circle(40)
    doubled = np.repeat(pts, 2, axis=0)
    closed = np.vstack([doubled, pts[:1]])
    (c,) = as_contours(closed)
    np.testing.assert_array_equal(c, pts)


def test_list_of_contours(make_circle):
    outer = make_circle(100, radius=0.4)
    inner = make_circle(60, radius=0.2, clockwise=True)
    contours = as_contours([outer, inner])
    assert [c.shape for c in contours] == [(100, 2), (60, 2)]


BAD_POINTS = {
    "two points": ([[0.0, 0.0], [1.0, 1.0]], "3 distinct"),
    "two distinct of five": ([[0, 0], [1, 0], [0, 0], [1, 0], [0, 0]], "3 distinct"),
    "coincident": (np.ones((10, 2)), "3 distinct"),
    "collinear": (np.c_[np.linspace(0, 1, 20), 2 * np.linspace(0, 1, 20) + 1], "collinear"),
    "collinear zig-zag": ([[0, 0], [2, 2], [1, 1], [3, 3], [0.5, 0.5]], "collinear"),
    "NaN": ([[0, 0], [1, 0], [np.nan, 1], [0, 1]], "nan"),
    "inf": ([[0, 0], [1, 0], [1, np.inf], [0, 1]], "nan or infinite"),
    "four columns": (np.zeros((10, 4)), "shape"),  # three: (x, y, z), see test_planar_points
    "one-dimensional": (np.arange(10.0), "shape"),
    "text": ([["a", "b"], ["c", "d"], ["e", "f"]], "number"),
    "empty": ([], "(n, 2)"),
    "empty array": (np.zeros((0, 2)), "3 distinct"),
}


@pytest.mark.parametrize("case", list(BAD_POINTS))
def test_bad_points_raise_input_error(case):
    points, words = BAD_POINTS[case]
    with pytest.raises(InputError) as info:
        as_contours(points)
    assert isinstance(info.value, AbffError) and isinstance(info.value, ValueError)
    assert words in str(info.value).lower()


def test_bad_contour_in_a_list_is_named(make_circle):
    with pytest.raises(InputError) as info:
        as_contours([make_circle(50), [[0, 0], [1, 1]]])
    assert "contour 1" in str(info.value)


def test_unordered_cloud_is_refused(make_circle, rng):
    pts = make_circle(200)
    shuffled = pts[rng.permutation(len(pts))]
    with pytest.raises(InputError) as info:
        as_contours(shuffled)
    message = str(info.value).lower()
    assert "order" in message  # says that an order along the outline is needed
    # with the check switched off the same points pass
    assert len(as_contours(shuffled, check_outline=False)) == 1


def test_slightly_noisy_ordered_outline_is_accepted(make_circle, rng):
    pts = make_circle(300) + rng.normal(0.0, 1e-3, (300, 2))
    as_contours(pts)


def test_signed_area_of_known_polygons():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    assert signed_area(square) == pytest.approx(4.0)
    assert signed_area(square[::-1]) == pytest.approx(-4.0)
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]])
    assert signed_area(triangle) == pytest.approx(1.5)


@pytest.mark.parametrize("clockwise", [False, True])
def test_outward_normals_of_a_circle_are_radial(make_circle, clockwise):
    centre = np.array([0.2, -0.4])
    pts = make_circle(64, radius=1.5, centre=centre, clockwise=clockwise)
    radial = (pts - centre) / 1.5
    normals = outward_normals(pts)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(normals, radial, atol=1e-12)
    np.testing.assert_allclose(outward_normals(pts, hole=True), -radial, atol=1e-12)


def test_outward_normals_of_a_square_edge():
    # mid-edge points of a counter-clockwise square: normals perpendicular, pointing out
    sq = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]], dtype=float)
    n = outward_normals(sq)
    np.testing.assert_allclose(n[[1, 3, 5, 7]], [[0, -1], [1, 0], [0, 1], [-1, 0]], atol=1e-14)


def test_frame_normalises_and_maps_back(rng):
    pts = rng.uniform(0, 1, (50, 2)) * [300.0, 120.0] + [1000.0, -50.0]
    frame = Frame.of([pts])
    local = frame.to_normalised(pts)
    assert np.max(np.ptp(local, axis=0)) == pytest.approx(1.0)
    np.testing.assert_allclose(0.5 * (local.min(axis=0) + local.max(axis=0)), 0.0, atol=1e-12)
    np.testing.assert_allclose(frame.to_input(local), pts, rtol=0, atol=1e-10)
    # a similarity: distances scale by one factor
    d_in = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
    d_loc = np.linalg.norm(local[1:] - local[:-1], axis=1)
    np.testing.assert_allclose(d_in / d_loc, frame.scale, rtol=1e-12)


# ---------------------------------------------------------------- load_points
SQUARE = np.array([[0.0, 0.0], [1.5, 0.0], [1.5, 2.25], [0.0, 2.25]])


def test_csv_with_header(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text("x,y\n0,0\n1.5,0\n1.5,2.25\n0,2.25\n", encoding="utf-8")
    np.testing.assert_array_equal(load_points(path), SQUARE)


def test_csv_with_spaces_and_capital_header(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text(" X , Y \n0, 0\n1.5 ,0\n1.5,  2.25\n0,2.25\n\n", encoding="utf-8")
    np.testing.assert_array_equal(load_points(path), SQUARE)


def test_headerless_csv(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text("0,0\n1.5,0\n1.5,2.25\n0,2.25\n", encoding="utf-8")
    np.testing.assert_array_equal(load_points(path), SQUARE)


def test_headerless_whitespace_text_with_comments(tmp_path):
    path = tmp_path / "pts.txt"
    path.write_text("# a square\n0 0\n1.5\t0\n  1.5   2.25\n0 2.25\n", encoding="utf-8")
    np.testing.assert_array_equal(load_points(path), SQUARE)


def test_full_precision_survives_text(tmp_path, rng):
    pts = rng.normal(size=(30, 2))
    path = tmp_path / "pts.csv"
    rows = "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in pts)
    path.write_text("x,y\n" + rows, encoding="utf-8")
    np.testing.assert_array_equal(load_points(path), pts)


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int32])
def test_npy(tmp_path, dtype):
    path = tmp_path / "pts.npy"
    np.save(path, (SQUARE * 4).astype(dtype))
    out = load_points(path)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, (SQUARE * 4).astype(dtype).astype(float))


def test_object_npy_is_refused_without_unpickling(tmp_path, monkeypatch):
    path = tmp_path / "evil.npy"
    np.save(path, np.array([[0, 0], [1, 0], [1, 1]], dtype=object), allow_pickle=True)
    calls = []
    real_load = np.load

    def spy(*args, **kwargs):
        calls.append(kwargs.get("allow_pickle", False))
        return real_load(*args, **kwargs)

    monkeypatch.setattr(np, "load", spy)
    with pytest.raises(PointsFileError):
        load_points(path)
    assert calls and not any(calls)  # np.load was never allowed to unpickle


BAD_FILES = {
    "three columns.csv": "x,y,z\n0,0,0\n1,0,0\n1,1,0\n",
    "text cell.csv": "x,y\n0,0\n1,zero\n1,1\n",
    "empty.csv": "",
    "header only.csv": "x,y\n",
    "one column.txt": "1\n2\n3\n",
    "nan.csv": "x,y\n0,0\nnan,1\n1,1\n",
    "inf.txt": "0 0\n1 inf\n1 1\n",
    "ragged.txt": "0 0\n1 1 1\n2 0\n",
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_text_files_raise_points_file_error(tmp_path, name):
    path = tmp_path / name
    path.write_text(BAD_FILES[name], encoding="utf-8")
    with pytest.raises(PointsFileError) as info:
        load_points(path)
    assert isinstance(info.value, AbffError) and isinstance(info.value, OSError)
    assert name in str(info.value)


def test_binary_garbage_raises(tmp_path):
    path = tmp_path / "garbage.csv"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(PointsFileError):
        load_points(path)


def test_corrupt_and_wrong_shape_npy(tmp_path):
    bad = tmp_path / "corrupt.npy"
    bad.write_bytes(b"\x93NUMPY\x01\x00garbage")
    with pytest.raises(PointsFileError):
        load_points(bad)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((5, 3)))
    with pytest.raises(PointsFileError) as info:
        load_points(wrong)
    assert "(N, 2)" in str(info.value)
    strings = tmp_path / "strings.npy"
    np.save(strings, np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(PointsFileError):
        load_points(strings)


def test_missing_file_is_named(tmp_path):
    for name in ("absent.csv", "absent.npy", "absent.txt"):
        with pytest.raises(PointsFileError) as info:
            load_points(tmp_path / name)
        assert name in str(info.value)


def test_a_directory_is_not_a_points_file(tmp_path):
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    with pytest.raises(PointsFileError):
        load_points(folder)


# ------------------------------------------------- (x, y, z) points in a plane
def test_planar_points_are_fitted_in_their_plane(make_circle):
    import pyvista as pv

    from abff_vtk import fit

    circle = pv.Circle(radius=0.3, resolution=80).translate((0.5, 0.5, 0.0))
    result = fit(circle.points, size=9)  # (N, 3), z = 0: a PyVista mesh's points
    assert result.curve.metadata["z"] == 0.0
    assert result.report.branches.count == 1 and result.report.error.rms < 1e-3
    assert any("z was dropped" in note for note in result.report.notes)
    lifted = fit(np.c_[make_circle(80), np.full(80, -2.25)], size=9)
    assert lifted.curve.metadata["z"] == -2.25
    as_list = as_contours([tuple(p) + (4.0,) for p in make_circle(20)])  # a list of triples
    assert [c.shape for c in as_list] == [(20, 2)]


def test_float32_rounding_of_a_plane_is_accepted(make_circle):
    import pyvista as pv

    from abff_vtk import fit

    mesh = pv.PolyData(np.c_[make_circle(80), np.full(80, 7.0)].astype(np.float32))
    turned = mesh.rotate_x(37).rotate_y(20).rotate_y(-20).rotate_x(-37)  # float32 round trip
    z = np.asarray(turned.points)[:, 2]
    assert turned.points.dtype == np.float32 and 0 < np.ptp(z) < 1e-5
    assert fit(turned.points, size=9).curve.metadata["z"] == pytest.approx(7.0, abs=1e-5)


@pytest.mark.parametrize("tilt", [30.0, 90.0])
def test_points_that_are_not_planar_are_refused(tilt, make_circle):
    import pyvista as pv

    mesh = pv.PolyData(np.c_[make_circle(80), np.zeros(80)]).rotate_x(tilt, point=(0.5, 0.5, 0))
    with pytest.raises(InputError, match="not planar") as info:
        as_contours(mesh.points)
    assert "z = constant" in str(info.value)  # and what to do about it
    wobble = np.c_[make_circle(80), 1e-4 * np.sin(np.arange(80))]  # 1e-4 of the extent
    with pytest.raises(InputError, match="not planar.*points\\[:, :2\\]"):
        as_contours(wobble)


def test_mixed_columns_and_a_contradicting_z_are_refused(make_circle):
    from abff_vtk import fit

    with pytest.raises(InputError, match="same columns"):
        as_contours([make_circle(40), np.c_[make_circle(20, radius=0.1), np.zeros(20)]])
    with pytest.raises(InputError, match='metadata "z"'):
        fit(np.c_[make_circle(40), np.zeros(40)], size=9, metadata={"z": 1.0})
