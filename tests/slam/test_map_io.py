"""map_server PGM + YAML files: byte-level layout, Nav2 thresholds, round trips, modes."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from navgym.slam import map_image, map_io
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


# ------------------------------------------------------------------------------------------ fail closed
GOOD_META = {
    "image": "m.pgm",
    "resolution": 0.05,
    "origin": [0.0, 0.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}


def _write_map(folder: Path, **meta: object) -> Path:
    """A 2 x 2 map (free, occupied / unknown, free) with ``meta`` overriding the good YAML."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([254, 0, 205, 254]))
    path = folder / "m.yaml"
    path.write_text(yaml.safe_dump({**GOOD_META, **meta}))
    return path


def test_image_outside_the_yaml_folder_is_refused_unless_allowed(tmp_path: Path) -> None:
    outside = _write_map(tmp_path / "elsewhere").parent / "m.pgm"
    for image in ("../elsewhere/m.pgm", str(outside)):
        y = _write_map(tmp_path / "maps", image=image)
        with pytest.raises(ValueError, match=r"'image'.*outside the YAML's folder") as err:
            load_map(y)
        assert str(y) in str(err.value)
        assert load_map(y, allow_external_image=True).to_ros().tolist() == [[-1, 0], [0, 100]]
    (tmp_path / "maps" / "link.pgm").symlink_to(outside)  # a symlink inside the folder pointing out
    y = _write_map(tmp_path / "maps", image="link.pgm")
    with pytest.raises(ValueError, match="outside the YAML's folder"):
        load_map(y)
    # an absolute path or a sub-folder inside the YAML's folder is fine
    (tmp_path / "maps" / "img").mkdir()
    (tmp_path / "maps" / "img" / "m.pgm").write_bytes((tmp_path / "maps" / "m.pgm").read_bytes())
    for image in (str(tmp_path / "maps" / "m.pgm"), "img/m.pgm", "img/../m.pgm"):
        assert load_map(_write_map(tmp_path / "maps", image=image)).shape == (2, 2)


def test_devices_and_fifos_are_refused_without_reading(tmp_path: Path) -> None:
    y = _write_map(tmp_path, image="/dev/null")
    with pytest.raises(ValueError, match="character device, not a regular file"):
        load_map(y, allow_external_image=True)
    os.mkfifo(tmp_path / "fifo.pgm")
    os.mkfifo(tmp_path / "fifo.yaml")
    errors: list[BaseException] = []

    def run() -> None:
        for call in (
            lambda: load_map(_write_map(tmp_path, image="fifo.pgm")),
            lambda: load_map(tmp_path / "fifo.yaml"),
            lambda: read_pgm(tmp_path / "fifo.pgm"),
        ):
            try:
                call()
            except BaseException as exc:
                errors.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout=30.0)  # a hang guard (opening a FIFO for reading blocks until a writer comes), not a timing
    if t.is_alive():  # release the blocked reader so the thread ends, then fail
        for name in ("fifo.pgm", "fifo.yaml"):
            os.close(os.open(tmp_path / name, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("load_map blocked on a FIFO")
    assert len(errors) == 3
    for exc in errors:
        assert isinstance(exc, ValueError) and "a FIFO, not a regular file" in str(exc)


def test_files_over_the_size_cap_are_refused_before_reading(tmp_path: Path) -> None:
    y = _write_map(tmp_path)
    size = (tmp_path / "m.pgm").stat().st_size
    assert load_map(y, max_image_bytes=size).shape == (2, 2)  # the cap is inclusive
    with pytest.raises(ValueError, match=f"{size} bytes, over the cap of {size - 1}"):
        load_map(y, max_image_bytes=size - 1)
    with open(tmp_path / "m.pgm", "r+b") as f:  # sparse: no disk or memory used until read
        f.truncate(map_io.MAX_IMAGE_BYTES + 1)
    with pytest.raises(ValueError, match="over the cap"):
        load_map(y)
    with pytest.raises(ValueError, match="over the cap"):
        read_pgm(tmp_path / "m.pgm")
    with open(y, "a") as f:  # a YAML padded with a comment past 1 MiB
        f.write("#" * map_io.MAX_YAML_BYTES + "\n")
    with pytest.raises(ValueError, match=r"map YAML is .* bytes, over the cap"):
        load_map(y)


def test_declared_raster_size_is_capped_before_allocating(tmp_path: Path) -> None:
    # a 6000 x 6000 header with a 4-byte body: refused for its size, not later for truncation
    (tmp_path / "m.pgm").write_bytes(b"P5\n6000 6000\n255\n" + bytes(4))
    y = tmp_path / "m.yaml"
    y.write_text(yaml.safe_dump(GOOD_META))
    with pytest.raises(ValueError, match=r"6000x6000 = 36000000 cells, over the cap of 16777216"):
        load_map(y)
    (tmp_path / "m.pgm").write_bytes(b"P5\n3 3\n255\n" + bytes(9))
    assert load_map(y, max_cells=9).shape == (3, 3)
    with pytest.raises(ValueError, match="max_cells"):
        load_map(y, max_cells=8)
    # a PNG compresses a huge blank raster into a few kB: the cap is checked on its header
    from PIL import Image

    Image.new("L", (5000, 4000), 254).save(tmp_path / "big.png")
    assert (tmp_path / "big.png").stat().st_size < 100_000
    y.write_text(yaml.safe_dump({**GOOD_META, "image": "big.png"}))
    with pytest.raises(ValueError, match="5000x4000 = 20000000 cells, over the cap"):
        load_map(y)
    Image.new("L", (4, 3), 254).save(tmp_path / "big.png")
    assert load_map(y).to_ros().tolist() == [[0] * 4] * 3


def test_yaml_aliases_are_refused(tmp_path: Path) -> None:
    _write_map(tmp_path)
    y = tmp_path / "m.yaml"
    y.write_text(
        "name: &n m.pgm\nimage: *n\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    with pytest.raises(ValueError, match=r"m.yaml: invalid map YAML.*alias \*n not allowed"):
        load_map(y)
    # the "billion laughs" shape (smaller here): nine lists of nine references to the previous one
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 6)]
    y.write_text("\n".join([*lines, yaml.safe_dump({**GOOD_META, "image": None}).replace("null", "*a5")]))
    with pytest.raises(ValueError, match=r"alias \*a0 not allowed"):
        load_map(y)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("resolution", -0.05, "must be > 0"),
        ("resolution", 0, "must be > 0"),
        ("resolution", float("nan"), "must be finite"),
        ("resolution", float("inf"), "must be finite"),
        ("resolution", "0.05", "must be a number"),
        ("resolution", True, "must be a number"),
        ("origin", [0.0, "a", 0.0], "must be a number"),
        ("origin", [float("nan"), 0.0, 0.0], "must be finite"),
        ("origin", [0.0, 0.0], "3 elements"),
        ("origin", [0.0, 0.0, 0.5], "yaw"),
        ("occupied_thresh", float("nan"), "must be finite"),
        ("occupied_thresh", 1.5, r"in \[0, 1\]"),
        ("free_thresh", float("nan"), "must be finite"),
        ("free_thresh", -0.1, r"in \[0, 1\]"),
        ("free_thresh", 0.65, "must be < 'occupied_thresh'"),
        ("free_thresh", 0.9, "must be < 'occupied_thresh'"),
        ("negate", 2, "0 or 1"),
        ("negate", "yes", "0 or 1"),
        ("mode", "fancy", "trinary, scale or raw"),
        ("mode", 3, "trinary, scale or raw"),
        ("image", 5, "non-empty file name"),
        ("image", "", "non-empty file name"),
        ("image", ["m.pgm"], "non-empty file name"),
    ],
)
def test_every_bad_value_names_the_key_and_the_file(tmp_path: Path, key: str, value: object, match: str) -> None:
    y = _write_map(tmp_path, **{key: value})
    with pytest.raises(ValueError, match=match) as err:
        load_map(y)
    assert str(y) in str(err.value) and f"'{key}'" in str(err.value)


@pytest.mark.parametrize(
    "data",
    [
        b"P5\n2 1\n100\n" + bytes([100, 200]),
        b"P2\n2 1\n15\n15 16\n",
        b"P5\n2 1\n1000\n" + np.array([1000, 1001], dtype=">u2").tobytes(),
    ],
)
def test_pgm_pixel_above_maxval_is_an_error(tmp_path: Path, data: bytes) -> None:
    (tmp_path / "m.pgm").write_bytes(data)
    with pytest.raises(ValueError, match=r"m.pgm: 1 PGM pixels exceed maxval .* at \(row 0, col 1\)"):
        read_pgm(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(GOOD_META))
    with pytest.raises(ValueError, match="exceed maxval"):
        load_map(tmp_path / "m.yaml")


def test_save_map_leaves_no_partial_files_and_keeps_the_old_map(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    g = OccupancyGrid.from_array(np.array([[0, 100], [-1, 0]]), 0.05)

    def fail(*_: object, **__: object) -> str:
        raise RuntimeError("disk full")

    with monkeypatch.context() as m:  # failing while serialising: nothing written at all
        m.setattr(map_io.yaml, "safe_dump", fail)
        with pytest.raises(RuntimeError, match="disk full"):
            save_map(g, tmp_path / "a.yaml")
    assert list(tmp_path.iterdir()) == []
    save_map(OccupancyGrid.from_array(np.zeros((3, 3), dtype=int), 0.1), tmp_path / "a.yaml")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert set(before) == {"a.yaml", "a.pgm"}
    calls = []
    real_fsync = os.fsync

    def fsync_fails_second(fd: int) -> None:  # the PGM is written, the YAML's write fails
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    with monkeypatch.context() as m:
        m.setattr(map_image.os, "fsync", fsync_fails_second)  # the atomic writes live in map_image
        with pytest.raises(OSError, match="No space left"):
            save_map(g, tmp_path / "a.yaml")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # old map intact, no temporaries
    back = load_map(save_map(g, tmp_path / "a.yaml"))
    assert back.to_ros().tolist() == g.to_ros().tolist()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pgm", "a.yaml"]
