"""map_server PGM + YAML files: byte-level layout, Nav2 thresholds, round trips, modes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from navgym.slam.grid import OccupancyGrid
from navgym.slam.map_io import load_map, read_pgm, save_map


def _pgm_raster(path: Path) -> tuple[bytes, np.ndarray]:
    data = path.read_bytes()
    header_end = 0
    for _ in range(3):  # "P5\n", "W H\n", "255\n" (our writer has no comments)
        header_end = data.index(b"\n", header_end) + 1
    return data[:header_end], np.frombuffer(data[header_end:], dtype=np.uint8)


def test_hand_made_asymmetric_map_saves_with_top_row_first(tmp_path: Path) -> None:
    v = np.zeros((3, 4), dtype=np.int64)  # row 0 = bottom (lowest y)
    v[2, 0] = 100  # top-left occupied
    v[0, 3] = -1  # bottom-right unknown
    g = OccupancyGrid.from_array(v, 0.1, (-1.0, 2.0))
    out = save_map(g, tmp_path / "m.yaml")
    header, raster = _pgm_raster(tmp_path / "m.pgm")
    assert header == b"P5\n4 3\n255\n"
    img = raster.reshape(3, 4)
    assert img[0].tolist() == [0, 254, 254, 254]  # first image row = highest y
    assert img[2].tolist() == [254, 254, 254, 205]
    meta = yaml.safe_load(out.read_text())
    assert meta["image"] == "m.pgm" and meta["mode"] == "trinary" and meta["negate"] == 0
    assert meta["origin"] == [-1.0, 2.0, 0.0] and meta["resolution"] == 0.1
    # 0.196 (not the 0.25 used to classify): pixel 205 (occ 0.19608) must reload as unknown, not free
    assert (meta["occupied_thresh"], meta["free_thresh"]) == (0.65, 0.196)


def test_hand_written_files_load_with_right_orientation_and_origin(tmp_path: Path) -> None:
    # 2 rows x 3 cols; the top image row has an obstacle at the left: world cell near (x0, y0 + 1.5 res)
    (tmp_path / "a.pgm").write_bytes(b"P5\n# made by hand\n3 2\n255\n" + bytes([0, 254, 254, 254, 205, 254]))
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.5\norigin: [10.0, -4.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    g = load_map(tmp_path / "a.yaml")
    assert g.shape == (2, 3) and g.origin_xy == (10.0, -4.0) and g.resolution_m == 0.5
    ros = g.to_ros()
    assert ros.tolist() == [[0, -1, 0], [100, 0, 0]]  # row 0 = bottom = last image row
    r, c = g.world_to_cell(np.array([10.25, -3.25]))  # centre of the top-left cell
    assert ros[r, c] == 100
    assert g.extent_m == (10.0, 11.5, -4.0, -3.0)


@pytest.mark.parametrize(
    ("value", "pixel"), [(0, 254), (25, 254), (26, 205), (50, 205), (64, 205), (65, 0), (100, 0), (-1, 205)]
)
def test_trinary_save_thresholds_follow_nav2(tmp_path: Path, value: int, pixel: int) -> None:
    g = OccupancyGrid.from_array(np.array([[value]]), 0.05)
    assert int(g.to_ros()[0, 0]) == value
    save_map(g, tmp_path / "t.yaml")
    _, raster = _pgm_raster(tmp_path / "t.pgm")
    assert raster.tolist() == [pixel]


def test_trinary_round_trip_is_lossless(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    v = rng.choice(np.array([-1, 0, 100]), size=(37, 53))
    g = OccupancyGrid.from_array(v, 0.05, (-3.2, 1.15))
    back = load_map(save_map(g, tmp_path / "r.yaml"))
    assert np.array_equal(back.to_ros(), g.to_ros())
    assert back.shape == g.shape and back.origin_xy == g.origin_xy and back.resolution_m == g.resolution_m
    # a mapped grid (intermediate values) round-trips to its trinary classes
    m = OccupancyGrid(2.0, 1.0, 0.05)
    m.update(np.array([0.3, 0.5, 0.0]), np.full(360, 0.6), np.ones(360, bool))
    back = load_map(save_map(m, tmp_path / "m.yaml")).to_ros()
    ros = m.to_ros()
    assert np.array_equal(back == 100, ros >= 65) and np.array_equal(back == 0, (ros >= 0) & (ros <= 25))


def test_turtlebot3_pixel_205_is_unknown_with_free_thresh_0_196(tmp_path: Path) -> None:
    (tmp_path / "tb3.pgm").write_bytes(b"P5\n3 1\n255\n" + bytes([205, 254, 0]))
    (tmp_path / "tb3.yaml").write_text(
        "image: tb3.pgm\nresolution: 0.05\norigin: [-10, -10, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    assert load_map(tmp_path / "tb3.yaml").to_ros().tolist() == [[-1, 0, 100]]


def test_scale_raw_and_negate_modes(tmp_path: Path) -> None:
    pixels = [0, 37, 128, 200, 254, 255]
    (tmp_path / "s.pgm").write_bytes(b"P5\n6 1\n255\n" + bytes(pixels))
    base = "image: s.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"
    occ = 1.0 - np.array(pixels) / 255.0
    for mode, negate in (("scale", 0), ("raw", 0), ("trinary", 1), ("scale", 1)):
        (tmp_path / "s.yaml").write_text(base + f"mode: {mode}\nnegate: {negate}\n")
        got = load_map(tmp_path / "s.yaml").to_ros()[0].tolist()
        o = 1.0 - occ if negate else occ
        if mode == "raw":
            expect = [p if p <= 100 else -1 for p in pixels]
        elif mode == "scale":
            expect = [100 if x > 0.65 else 0 if x < 0.25 else int(np.rint((x - 0.25) / 0.4 * 100)) for x in o]
        else:
            expect = [100 if x > 0.65 else 0 if x < 0.25 else -1 for x in o]
        assert got == expect, (mode, negate)


def test_pgm_ascii_and_16_bit(tmp_path: Path) -> None:
    (tmp_path / "p2.pgm").write_bytes(b"P2\n2 1\n15\n0 15\n")
    pix, maxval = read_pgm(tmp_path / "p2.pgm")
    assert maxval == 15 and pix.tolist() == [[0.0, 15.0]]
    (tmp_path / "p16.pgm").write_bytes(b"P5 2 1 65535\n" + np.array([1, 65535], dtype=">u2").tobytes())
    pix, maxval = read_pgm(tmp_path / "p16.pgm")
    assert maxval == 65535 and pix.tolist() == [[1.0, 65535.0]]


def test_bad_files_raise_value_error(tmp_path: Path) -> None:
    (tmp_path / "b.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([0, 0, 0, 0]))
    good = {
        "image": "b.pgm",
        "resolution": 0.05,
        "origin": [0, 0, 0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.25,
    }
    for bad, match in (
        ({"origin": [0, 0]}, "3 elements"),
        ({"origin": [0, 0, 0.5]}, "yaw"),
        ({"mode": "fancy"}, "mode"),
        ({"negate": 2}, "negate"),
    ):
        (tmp_path / "b.yaml").write_text(yaml.safe_dump({**good, **bad}))
        with pytest.raises(ValueError, match=match):
            load_map(tmp_path / "b.yaml")
    (tmp_path / "t.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(3))
    with pytest.raises(ValueError, match="truncated"):
        read_pgm(tmp_path / "t.pgm")
    with pytest.raises(ValueError, match="free_thresh"):
        save_map(OccupancyGrid(1, 1, 0.5), tmp_path / "x.yaml", occupied_thresh=0.2, free_thresh=0.3)
