"""Tests of dynmtf.io on real files written in the test (OpenImageIO, tifffile, rawpy)."""

from __future__ import annotations

import pickle
import re

import numpy as np
import OpenImageIO as oiio
import pytest
import tifffile

from dynmtf import io as rio
from dynmtf import mtf
from dynmtf.io import (
    FrameIOError,
    StreamingWriter,
    probe,
    read_frame,
    read_region,
    write_frame,
)

RNG = np.random.default_rng(12345)


def _oiio_write(path, data, dtype, attrs=(), tile=None):
    """Write a test input with OpenImageIO directly (independent of write_frame)."""
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[..., None]
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, dtype)
    spec.attribute("tiff:write_exif", 0)
    for k, v in attrs:
        spec.attribute(k, v)
    if tile:
        spec.tile_height, spec.tile_width = tile
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(np.ascontiguousarray(data)), out.geterror()
    assert out.close()
    assert not out.geterror()


def _listing(d):
    return sorted(p.name for p in d.iterdir())


# ----------------------------------------------------------------- TIFF / PNG / EXR
def test_uint16_tiff_roundtrip_keeps_depth_resolution_orientation_description(tmp_path):
    src = tmp_path / "in.tif"
    a = RNG.integers(0, 65536, size=(37, 53), dtype=np.uint16)
    _oiio_write(
        src,
        a,
        "uint16",
        [
            ("XResolution", 300.0),
            ("YResolution", 300.0),
            ("ResolutionUnit", "in"),
            ("Orientation", 6),
            ("ImageDescription", "frame 7 of the pass"),
        ],
    )
    f = read_frame(src)
    assert f.dtype == np.uint16 and f.pixels.dtype == np.float32
    assert f.shape == (37, 53) and f.kind == "oiio" and f.format == "tiff"
    np.testing.assert_array_equal(f.pixels, a.astype(np.float32))  # native scale, not 0..1
    out = tmp_path / "out.tif"
    rep = write_frame(out, f.pixels, like=f, provenance={"method": "wiener", "balance": 0.01})
    assert rep.dtype == np.uint16 and rep.clipped == 0 and rep.nonfinite == 0
    g = read_frame(out)
    assert g.dtype == np.uint16
    np.testing.assert_array_equal(g.pixels, f.pixels)
    for key in ("XResolution", "YResolution", "ResolutionUnit", "Orientation", "ImageDescription"):
        assert g.metadata[key] == f.metadata[key], key
    assert g.metadata["Orientation"] == 6
    assert g.metadata["Software"].startswith("dynmtf ")
    assert g.provenance["method"] == "wiener" and g.provenance["balance"] == 0.01
    assert g.provenance["tool"] == "dynmtf"
    # an independent reader sees a plain 16-bit TIFF with the same pixels
    np.testing.assert_array_equal(tifffile.imread(out), a)


def test_uint16_write_clips_honestly_and_counts(tmp_path):
    px = np.array([[-5.0, 0.4, 65535.4], [70000.0, np.nan, 1234.6]], dtype=np.float32)
    rep = write_frame(tmp_path / "c.tif", px, dtype="uint16")
    assert rep.clipped == 2 and rep.nonfinite == 1 and rep.dtype == np.uint16
    got = tifffile.imread(tmp_path / "c.tif")
    np.testing.assert_array_equal(got, [[0, 0, 65535], [65535, 0, 1235]])


@pytest.mark.parametrize(
    ("dtype", "oiio_type"), [(np.uint8, "uint8"), (np.float32, "float"), (np.int16, "int16")]
)
def test_tiff_depths_roundtrip(tmp_path, dtype, oiio_type):
    info = np.iinfo(dtype) if np.dtype(dtype).kind in "iu" else None
    if info is None:
        a = RNG.normal(size=(20, 30, 3)).astype(dtype) * 1000
    else:
        a = RNG.integers(info.min, min(int(info.max), 2**24) + 1, size=(20, 30, 3)).astype(dtype)
    src = tmp_path / "in.tif"
    _oiio_write(src, a, oiio_type)
    f = read_frame(src)
    assert f.dtype == dtype and f.shape == (20, 30, 3)
    np.testing.assert_array_equal(f.pixels, a.astype(np.float32))
    write_frame(tmp_path / "out.tif", f.pixels, like=f)
    g = read_frame(tmp_path / "out.tif")
    assert g.dtype == dtype
    np.testing.assert_array_equal(g.pixels, f.pixels)


@pytest.mark.parametrize("dtype", [np.uint32, np.int32])
def test_32bit_integer_tiff_roundtrip(tmp_path, dtype):
    a = RNG.integers(0, 2**24, size=(10, 12)).astype(dtype)
    tifffile.imwrite(tmp_path / "in.tif", a)  # written independently of OIIO
    f = read_frame(tmp_path / "in.tif")
    assert f.dtype == dtype
    np.testing.assert_array_equal(f.pixels, a)
    write_frame(tmp_path / "out.tif", f.pixels, like=f)
    np.testing.assert_array_equal(tifffile.imread(tmp_path / "out.tif"), a)
    assert tifffile.imread(tmp_path / "out.tif").dtype == dtype


def test_png_8bit_rgb_roundtrip(tmp_path):
    a = RNG.integers(0, 256, size=(24, 31, 3), dtype=np.uint8)
    src = tmp_path / "in.png"
    _oiio_write(src, a, "uint8", [("ImageDescription", "png frame")])
    f = read_frame(src)
    assert f.dtype == np.uint8 and f.format == "png" and f.channels == ("R", "G", "B")
    assert f.pixels.max() > 1.5  # 0..255 scale
    np.testing.assert_array_equal(f.pixels, a)
    rep = write_frame(tmp_path / "out.png", f.pixels + 0.3, like=f)
    assert rep.dtype == np.uint8 and rep.clipped == 0
    g = read_frame(tmp_path / "out.png")
    assert g.dtype == np.uint8 and g.metadata["ImageDescription"] == "png frame"
    np.testing.assert_array_equal(g.pixels, a)


def test_float_exr_keeps_values_and_provenance_attributes(tmp_path):
    a = RNG.normal(size=(16, 20, 3)).astype(np.float32) * 1e4
    src = tmp_path / "in.exr"
    _oiio_write(src, a, "float")
    f = read_frame(src)
    assert f.dtype == np.float32 and f.format == "openexr"
    motion = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    out = tmp_path / "out.exr"
    write_frame(
        out,
        f.pixels * 2,
        like=f,
        provenance={"motion": motion, "method": "rl", "parameters": {"iterations": 5}},
    )
    g = read_frame(out)
    assert g.dtype == np.float32
    np.testing.assert_array_equal(g.pixels, a * 2)
    # read the attribute with OIIO directly too: it is stored in the file
    inp = oiio.ImageInput.open(str(out))
    text = inp.spec().getattribute("dynmtf:provenance")
    inp.close()
    assert '"method":"rl"' in text
    prov = g.provenance
    assert prov["parameters"] == {"iterations": 5}
    assert prov["motion"]["type"] == "Motion" and prov["motion"]["exposure"] == 1.0
    assert prov["motion"]["linear"]["velocity"] == 12.0
    assert prov["motion"]["vibrations"][0]["amplitude"] == 8.0


def test_half_exr_and_nan_kept_in_float(tmp_path):
    a = np.array([[1.0, np.nan], [1e6, -2.5]], dtype=np.float32)
    rep = write_frame(tmp_path / "h.exr", a, dtype="half")
    assert rep.dtype == np.float16 and rep.clipped == 1  # 1e6 > half max
    g = read_frame(tmp_path / "h.exr")
    assert g.dtype == np.float16
    assert np.isnan(g.pixels[0, 1]) and g.pixels[1, 0] == 65504.0 and g.pixels[1, 1] == -2.5


def test_jpeg2000_and_fits(tmp_path):
    a = RNG.integers(0, 65536, size=(40, 40), dtype=np.uint16)
    write_frame(tmp_path / "a.jp2", a, dtype=np.uint16)
    f = read_frame(tmp_path / "a.jp2")
    assert f.dtype == np.uint16 and f.format == "jpeg2000"
    np.testing.assert_array_equal(f.pixels, a)  # lossless by default
    b = RNG.normal(size=(12, 14)).astype(np.float32)
    write_frame(tmp_path / "b.fits", b)
    g = read_frame(tmp_path / "b.fits")
    assert g.dtype == np.float32 and g.format == "fits"
    np.testing.assert_array_equal(g.pixels, b)


def test_format_that_cannot_hold_the_type_is_an_error(tmp_path):
    a = np.zeros((8, 8), np.float32)
    with pytest.raises(FrameIOError, match=r"x\.jpg.*cannot store uint16"):
        write_frame(tmp_path / "x.jpg", a, dtype="uint16")
    with pytest.raises(FrameIOError, match=r"x\.fits.*cannot store uint16"):
        write_frame(tmp_path / "x.fits", a, dtype="uint16")
    assert _listing(tmp_path) == []


# ----------------------------------------------------------------- GeoTIFF
GEOKEYS = (1, 1, 0, 4, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326, 2049, 34737, 7, 0)
GEO_EXTRATAGS = [
    (33550, "d", 3, (0.00025, 0.00025, 0.0), True),
    (33922, "d", 6, (0.0, 0.0, 0.0, -105.75, 40.5, 0.0), True),
    (34735, "H", len(GEOKEYS), GEOKEYS, True),
    (34737, "s", 0, "WGS 84|", True),
    (42113, "s", 0, "0", True),
]


@pytest.mark.parametrize(("byteorder", "bigtiff"), [("<", False), (">", False), ("<", True)])
def test_geotiff_georeferencing_survives_read_and_write(tmp_path, byteorder, bigtiff):
    a = RNG.integers(0, 4000, size=(30, 40), dtype=np.uint16)
    src = tmp_path / "geo.tif"
    tifffile.imwrite(
        src, a, extratags=GEO_EXTRATAGS, byteorder=byteorder, description="landsat-ish"
    )
    f = read_frame(src)
    assert set(f.geotiff) == {33550, 33922, 34735, 34737, 42113}
    assert f.geotiff[33922].value == (0.0, 0.0, 0.0, -105.75, 40.5, 0.0)
    out = tmp_path / "restored.tif"
    rep = write_frame(out, f.pixels, like=f, bigtiff=bigtiff, provenance={"method": "x"})
    assert rep.notes == ()
    with tifffile.TiffFile(src) as t0, tifffile.TiffFile(out) as t1:
        assert t1.is_bigtiff == bigtiff
        assert t1.geotiff_metadata == t0.geotiff_metadata
        assert t1.geotiff_metadata["ModelTiepoint"] == [0.0, 0.0, 0.0, -105.75, 40.5, 0.0]
        assert t1.geotiff_metadata["GeographicTypeGeoKey"] == 4326
        tags1 = t1.pages[0].tags
        assert tags1[42113].value == "0" and tags1[34737].value == "WGS 84|"
        np.testing.assert_array_equal(t1.pages[0].asarray(), a)
    # OIIO still reads it, with the description, and read_frame sees the tags again
    g = read_frame(out)
    np.testing.assert_array_equal(g.pixels, a)
    assert g.metadata["ImageDescription"] == "landsat-ish"
    assert {k: v.value for k, v in g.geotiff.items()} == {k: v.value for k, v in f.geotiff.items()}
    assert g.provenance["method"] == "x"


def test_geotiff_tags_not_carried_into_png_or_other_shape(tmp_path):
    src = tmp_path / "geo.tif"
    tifffile.imwrite(src, np.zeros((10, 12), np.uint16), extratags=GEO_EXTRATAGS)
    f = read_frame(src)
    rep = write_frame(tmp_path / "o.png", f.pixels, like=f)
    assert any("GeoTIFF" in n and "png" in n for n in rep.notes)
    rep = write_frame(tmp_path / "crop.tif", f.pixels[:5], like=f)
    assert any("GeoTIFF" in n and "shape" in n for n in rep.notes)
    with tifffile.TiffFile(tmp_path / "crop.tif") as t:
        assert 33922 not in t.pages[0].tags


# ----------------------------------------------------------------- RAW (DNG)
BLACK, WHITE = 256, 4095


def _write_dng(path, mosaic):
    extratags = [
        (33421, "H", 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, "B", 4, (0, 1, 1, 2), True),  # CFAPattern RGGB
        (50706, "B", 4, (1, 4, 0, 0), True),  # DNGVersion
        (50707, "B", 4, (1, 1, 0, 0), True),  # DNGBackwardVersion
        (50708, "s", 0, "dynmtf test camera", True),  # UniqueCameraModel
        (50714, "H", 1, (BLACK,), True),  # BlackLevel
        (50717, "H", 1, (WHITE,), True),  # WhiteLevel
        (50721, "2i", 9, (1, 1, 0, 1, 0, 1, 0, 1, 1, 1, 0, 1, 0, 1, 0, 1, 1, 1), True),
        (50728, "2I", 3, (1, 1, 1, 1, 1, 1), True),  # AsShotNeutral: white balance 1
        (50778, "H", 1, (21,), True),  # CalibrationIlluminant1 D65
    ]
    tifffile.imwrite(path, mosaic, photometric=32803, extratags=extratags)


def _mosaic(h=32, w=48):
    m = np.empty((h, w), np.uint16)
    m[0::2, 0::2] = 1200  # R
    m[0::2, 1::2] = 1000  # G
    m[1::2, 0::2] = 1000  # G
    m[1::2, 1::2] = 3000  # B
    return m


def test_dng_cfa_mode_applies_black_and_white_levels(tmp_path):
    m = _mosaic()
    m[5, 7] = BLACK  # exactly black
    m[6, 6] = WHITE  # exactly white
    path = tmp_path / "frame.dng"
    _write_dng(path, m)
    f = read_frame(path, raw_mode="cfa")
    assert f.kind == "raw" and f.cfa is not None and f.shape == m.shape
    assert f.cfa.colors == "RGBG" and f.cfa.white == WHITE
    assert f.cfa.black == (BLACK,) * 4
    expect = (m.astype(np.float64) - BLACK) / (WHITE - BLACK)
    np.testing.assert_allclose(f.pixels, expect, rtol=0, atol=1e-6)
    assert f.pixels[5, 7] == 0.0 and f.pixels[6, 6] == 1.0
    assert f.cfa.plane_names() == ["R@0,0", "G@0,1", "G@1,0", "B@1,1"]
    planes = rio.split_cfa(f.pixels, f.cfa)
    assert planes.shape == (4, 16, 24)
    np.testing.assert_allclose(
        planes[0][planes[0] != 1.0], (1200 - BLACK) / (WHITE - BLACK), rtol=1e-6
    )
    assert planes[3][2, 3] == 0.0  # the black pixel m[5, 7] is a blue site
    blue = np.delete(planes[3].ravel(), 2 * 24 + 3)
    np.testing.assert_allclose(blue, (3000 - BLACK) / (WHITE - BLACK), rtol=1e-6)
    np.testing.assert_array_equal(rio.merge_cfa(planes, f.cfa, m.shape), f.pixels)


def test_split_merge_cfa_odd_shape():
    m = np.arange(7 * 9, dtype=np.float32).reshape(7, 9)
    pat = np.array([[0, 1], [3, 2]])
    planes = rio.split_cfa(m, pat)
    assert planes.shape == (4, 4, 5)
    np.testing.assert_array_equal(rio.merge_cfa(planes, pat, m.shape), m)


def test_dng_rgb_mode_is_linear(tmp_path):
    path = tmp_path / "frame.dng"
    m = _mosaic()
    # a brightest pixel between 0.75 * white and white: LibRaw's default adjust_maximum_thr
    # would take it as the white level and scale everything by (4095-256)/(3500-256) ~ 1.18
    m[0, 0] = 3500
    _write_dng(path, m)
    f = read_frame(path)
    assert f.dtype == np.uint16 and f.shape == (32, 48, 3) and f.kind == "raw"
    inner = f.pixels[4:-4, 4:-4].reshape(-1, 3)
    expect = [(v - BLACK) / (WHITE - BLACK) * 65535 for v in (1200, 1000, 3000)]
    # linear: no gamma, no auto-brightness, no adjust_maximum rescaling (~1.12)
    np.testing.assert_allclose(inner, np.broadcast_to(expect, inner.shape), atol=1.0)
    info = probe(path)
    assert info.shape == (32, 48, 3) and info.kind == "raw" and info.dtype == np.uint16
    # a RAW frame is written through OIIO keeping its 16-bit scale
    rep = write_frame(tmp_path / "rgb.tif", f.pixels, like=f)
    assert rep.dtype == np.uint16
    np.testing.assert_array_equal(read_frame(tmp_path / "rgb.tif").pixels, f.pixels)


# ----------------------------------------------------------------- failures
def test_truncated_tiff_is_a_clear_error(tmp_path):
    a = RNG.integers(0, 65536, size=(100, 80), dtype=np.uint16)
    good = tmp_path / "good.tif"
    tifffile.imwrite(good, a, rowsperstrip=10)  # directory first, strips after
    data = good.read_bytes()
    bad = tmp_path / "cut.tif"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameIOError, match=r"cut\.tif.*(truncated|Read error)") as ei:
        read_frame(bad)
    assert ei.value.path == bad
    # rows before the cut can still be read as a region, rows after cannot
    np.testing.assert_array_equal(read_region(bad, 0, 10, 0, 80), a[:10])
    with pytest.raises(FrameIOError, match=r"cut\.tif.*rows 80:90"):
        read_region(bad, 80, 90, 0, 80)
    # OIIO writes the directory last: cutting that file fails at open
    _oiio_write(tmp_path / "oiio.tif", a, "uint16")
    data = (tmp_path / "oiio.tif").read_bytes()
    (tmp_path / "cut2.tif").write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameIOError, match=r"cut2\.tif.*cannot open"):
        read_frame(tmp_path / "cut2.tif")


@pytest.mark.parametrize(
    ("name", "content", "pattern"),
    [
        ("garbage.tif", b"II*\x00" + b"garbage" * 10, r"garbage\.tif: cannot open"),
        ("empty.png", b"", r"empty\.png: cannot open"),
        ("bad.dng", b"not a raw file at all" * 20, r"bad\.dng: rawpy cannot open"),
        ("thing.xyz", b"hello", r"thing\.xyz: cannot open.*format"),
    ],
)
def test_corrupt_files(tmp_path, name, content, pattern):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(FrameIOError, match=pattern):
        read_frame(tmp_path / name)
    with pytest.raises(FrameIOError, match=pattern):
        probe(tmp_path / name)


def test_truncated_png(tmp_path):
    _oiio_write(tmp_path / "p.png", RNG.integers(0, 256, (60, 60), dtype=np.uint8), "uint8")
    data = (tmp_path / "p.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameIOError, match=r"cut\.png: cannot read pixels"):
        read_frame(tmp_path / "cut.png")


@pytest.mark.parametrize("name", ["missing.tif", "missing.dng"])
def test_missing_file(tmp_path, name):
    with pytest.raises(FrameIOError, match=re.escape(name) + ": no such file") as ei:
        read_frame(tmp_path / name)
    assert isinstance(ei.value, ValueError)
    with pytest.raises(FrameIOError, match="no such file"):
        probe(tmp_path / name)


def test_error_is_picklable():
    e = FrameIOError("/x/y.tif", "cannot open: broken")
    e2 = pickle.loads(pickle.dumps(e))
    assert str(e2) == str(e) == "/x/y.tif: cannot open: broken"


def test_write_errors_name_the_file(tmp_path):
    with pytest.raises(FrameIOError, match=r"nodir.*does not exist"):
        write_frame(tmp_path / "nodir" / "o.tif", np.zeros((4, 4), np.float32))
    with pytest.raises(FrameIOError, match=r"o\.xyz: cannot write"):
        write_frame(tmp_path / "o.xyz", np.zeros((4, 4), np.float32))
    with pytest.raises(FrameIOError, match=r"o\.tif: pixels must be"):
        write_frame(tmp_path / "o.tif", np.zeros((4,), np.float32))
    assert _listing(tmp_path) == []


# ----------------------------------------------------------------- overwrite / atomicity
def test_overwrite_refused_unless_asked_and_input_never_overwritten(tmp_path):
    src = tmp_path / "in.tif"
    a = np.full((8, 8), 7, np.uint16)
    _oiio_write(src, a, "uint16")
    f = read_frame(src)
    out = tmp_path / "out.tif"
    write_frame(out, f.pixels, like=f)
    with pytest.raises(FrameIOError, match=r"out\.tif: output exists.*overwrite=True"):
        write_frame(out, f.pixels + 1, like=f)
    np.testing.assert_array_equal(read_frame(out).pixels, 7)
    write_frame(out, f.pixels + 1, like=f, overwrite=True)
    np.testing.assert_array_equal(read_frame(out).pixels, 8)
    with pytest.raises(FrameIOError, match=r"in\.tif: refusing to overwrite the input"):
        write_frame(src, f.pixels + 1, like=f, overwrite=True)
    with pytest.raises(FrameIOError, match="refusing to overwrite the input"):
        write_frame(tmp_path / "." / "in.tif", f.pixels, overwrite=True, protect=[src])
    np.testing.assert_array_equal(read_frame(src).pixels, 7)
    assert _listing(tmp_path) == ["in.tif", "out.tif"]


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise KeyboardInterrupt("simulated interruption after the pixels were written")

    monkeypatch.setattr(rio.write, "_post_tags", boom)
    out = tmp_path / "o.tif"
    with pytest.raises(KeyboardInterrupt):
        write_frame(out, np.ones((64, 64), np.float32))
    assert _listing(tmp_path) == []
    # with overwrite=True the previous output survives intact
    monkeypatch.undo()
    write_frame(out, np.full((4, 4), 3.0, np.float32))
    monkeypatch.setattr(rio.write, "_post_tags", boom)
    with pytest.raises(KeyboardInterrupt):
        write_frame(out, np.ones((64, 64), np.float32), overwrite=True)
    assert _listing(tmp_path) == ["o.tif"]
    np.testing.assert_array_equal(read_frame(out).pixels, 3.0)


def test_failure_inside_oiio_write_leaves_nothing(tmp_path):
    # an 8x8 JPEG 2000 fails inside OIIO (reported only through geterror)
    with pytest.raises(FrameIOError, match=r"tiny\.jp2: write failed"):
        write_frame(tmp_path / "tiny.jp2", np.ones((8, 8), np.float32), dtype="uint8")
    assert _listing(tmp_path) == []


# ----------------------------------------------------------------- regions, probe, streaming
@pytest.mark.parametrize("tile", [None, (16, 16)])
def test_region_reads_equal_slices(tmp_path, tile):
    a = RNG.integers(0, 65536, size=(70, 90, 3), dtype=np.uint16)
    path = tmp_path / "r.tif"
    _oiio_write(path, a, "uint16", tile=tile)
    info = probe(path)
    assert info.shape == (70, 90, 3) and info.dtype == np.uint16
    assert info.tile == tile and info.channels == ("R", "G", "B")
    for y0, y1, x0, x1 in [(0, 70, 0, 90), (5, 9, 3, 50), (17, 65, 33, 90), (69, 70, 0, 1)]:
        np.testing.assert_array_equal(read_region(path, y0, y1, x0, x1), a[y0:y1, x0:x1])
    with pytest.raises(FrameIOError, match=r"r\.tif: region .* outside the 70x90"):
        read_region(path, 60, 80, 0, 10)


def test_region_single_channel_and_exr(tmp_path):
    a = RNG.normal(size=(33, 21)).astype(np.float32)
    write_frame(tmp_path / "a.exr", a)
    np.testing.assert_array_equal(read_region(tmp_path / "a.exr", 3, 30, 2, 19), a[3:30, 2:19])
    assert probe(tmp_path / "a.exr").shape == (33, 21)


def test_streaming_writer_bands(tmp_path):
    src = tmp_path / "geo.tif"
    a = RNG.integers(0, 60000, size=(50, 40), dtype=np.uint16)
    tifffile.imwrite(src, a, extratags=GEO_EXTRATAGS, description="band test")
    f = read_frame(src)
    out = tmp_path / "s.tif"
    with StreamingWriter(out, f.shape, like=f, provenance={"method": "bands"}) as w:
        for y0 in range(0, 50, 16):
            band = f.pixels[y0 : y0 + 16].copy()
            if y0 == 16:
                band[0, :3] = 70000.0  # 3 clipped samples
            w.write_rows(band, y0=y0)
        assert not out.exists()  # nothing appears before the end
    assert w.report.clipped == 3 and w.report.dtype == np.uint16
    g = read_frame(out)
    expect = a.astype(np.float32)
    expect[16, :3] = 65535
    np.testing.assert_array_equal(g.pixels, expect)
    assert g.metadata["ImageDescription"] == "band test"
    assert g.provenance["method"] == "bands"
    with tifffile.TiffFile(out) as t:
        assert t.geotiff_metadata["ModelTiepoint"][3:5] == [-105.75, 40.5]
    assert _listing(tmp_path) == ["geo.tif", "s.tif"]


def test_streaming_writer_exception_or_incomplete_leaves_nothing(tmp_path):
    out = tmp_path / "s.exr"
    with pytest.raises(RuntimeError, match="stop"), StreamingWriter(out, (20, 10, 3)) as w:
        w.write_rows(np.zeros((8, 10, 3), np.float32))
        raise RuntimeError("stop")
    assert _listing(tmp_path) == []
    with (
        pytest.raises(FrameIOError, match=r"s\.exr: only 8 of 20 rows"),
        StreamingWriter(out, (20, 10, 3)) as w,
    ):
        w.write_rows(np.zeros((8, 10, 3), np.float32))
    assert _listing(tmp_path) == []
    with (
        pytest.raises(FrameIOError, match=r"in order: expected y0=0, got 4"),
        StreamingWriter(out, (20, 10, 3)) as w,
    ):
        w.write_rows(np.zeros((8, 10, 3), np.float32), y0=4)
    assert _listing(tmp_path) == []


def test_streaming_writer_refuses_existing_output(tmp_path):
    out = tmp_path / "s.tif"
    write_frame(out, np.zeros((4, 4), np.float32))
    with pytest.raises(FrameIOError, match="output exists"), StreamingWriter(out, (4, 4)):
        pass
    with StreamingWriter(out, (4, 4), overwrite=True) as w:
        w.write_rows(np.ones((4, 4), np.float32))
    np.testing.assert_array_equal(read_frame(out).pixels, 1.0)


def test_a_float64_file_keeps_float64(tmp_path):
    # float32 would overflow past 3.4e38 and round an offset of 1e6 to 0.06
    p = tmp_path / "f64.tif"
    values = np.array([[1e6 + 1e-3, 1e6], [1e300, -2.5e-310]])
    tifffile.imwrite(p, values)  # float64 samples, written without OpenImageIO
    f = rio.read_frame(p)
    assert f.pixels.dtype == np.float64 and f.dtype == np.float64
    np.testing.assert_array_equal(f.pixels, values)
    np.testing.assert_array_equal(rio.read_region(p, 0, 1, 0, 2), values[:1])
    for name, kw in (("zip.tif", {"compression": "zlib"}), ("rgb.tif", {"photometric": "rgb"})):
        q = tmp_path / name
        stack = np.dstack([values, -values, 2 * values]) if name == "rgb.tif" else values
        tifffile.imwrite(q, stack, **kw)  # not mapped: compressed; three channels
        np.testing.assert_array_equal(rio.read_region(q, 1, 2, 0, 2), stack[1:2])
    p32 = tmp_path / "f32.tif"
    tifffile.imwrite(p32, values[:1].astype(np.float32))
    assert rio.read_frame(p32).pixels.dtype == np.float32


def test_masked_pixels_are_the_nodata_and_the_saturated_ones():
    f = rio.Frame(np.array([[0.0, 7.0], [65535.0, 9.0]], np.float32), np.dtype(np.uint16))
    assert f.saturation == 65535.0
    np.testing.assert_array_equal(np.isnan(f.masked()), [[False, False], [True, False]])
    assert rio.Frame(np.zeros((2, 2), np.float32), np.dtype(np.float32)).saturation is None
