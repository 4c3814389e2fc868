"""``dynmtf evaluate`` on awkward inputs: frames with no finite pixel or too small, an
output folder that cannot take the file, files with no scene, references that cannot be
compared with, and names with glob characters."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tifffile
from click.testing import CliRunner

from dynmtf.cli.main import main
from dynmtf.restore import quality
from tests.cli_helpers import SCENE_ARGS


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def frame(seed: int = 0, size: int = 32) -> np.ndarray:
    """A small smooth frame with noise, float32 in [0, 1] (no provenance when written)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    return (0.5 + 0.3 * np.sin(6 * x + 3 * y) + 0.01 * rng.standard_normal((size, size))).astype(
        np.float32
    )


def strict(path):
    """The JSON output, read refusing NaN and infinities (standard JSON has neither)."""

    def refuse(name):
        raise AssertionError(f"{path} holds {name}")

    return json.loads(path.read_text(), parse_constant=refuse)["files"]


@pytest.mark.parametrize("fill", [np.nan, np.inf])
def test_a_frame_with_no_finite_pixel_fails_alone(tmp_path, fill):
    bad, good = tmp_path / "bad.tif", tmp_path / "good.tif"
    tifffile.imwrite(bad, np.full((32, 32), fill, np.float32))
    tifffile.imwrite(good, frame())
    res = run(["evaluate", bad, good, "-o", tmp_path / "q.json"])
    assert res.exit_code == 1, res.output
    assert f"{bad} has no finite pixels" in res.output
    rows = {r["file"]: r for r in strict(tmp_path / "q.json")}
    assert rows[str(bad)]["status"] == "failed"
    assert rows[str(good)]["status"] == "ok" and rows[str(good)]["noise_output"] > 0


def test_no_reference_says_when_a_frame_has_no_finite_pixel():
    with pytest.raises(ValueError, match="no finite pixels"):
        quality.no_reference(np.full((8, 8), np.nan), np.zeros((8, 8)), None)


@pytest.mark.parametrize("shape", [(1, 1), (1, 40), (40, 1)])
def test_a_frame_too_small_fails_naming_its_size_and_the_minimum(tmp_path, shape):
    f = tmp_path / "tiny.tif"
    tifffile.imwrite(f, np.ones(shape, np.float32))
    res = run(["evaluate", f, "-o", tmp_path / "q.json"])
    assert res.exit_code == 1, res.output
    (row,) = strict(tmp_path / "q.json")
    assert row["status"] == "failed"
    assert f"{shape[0]} x {shape[1]} pixels" in row["error"] and "at least 2 x 2" in row["error"]
    assert "mtf_nyquist_x_before" not in row


def test_an_output_folder_that_cannot_exist_is_a_usage_error_before_any_work(tmp_path):
    src = tmp_path / "f.tif"
    tifffile.imwrite(src, frame())
    afile = tmp_path / "afile"
    afile.write_text("x")
    for target in (afile / "q.json", afile / "sub" / "q.json"):
        res = run(["evaluate", src, "-o", target])
        assert res.exit_code == 2, res.output
        assert "cannot write there" in res.output or "is not a folder" in res.output
        assert str(target.parent) in res.output and "Traceback" not in res.output
    # a missing folder is made, as dynmtf restore makes its own
    res = run(["evaluate", src, "-o", tmp_path / "new" / "q.json"])
    assert res.exit_code == 0, res.output
    assert strict(tmp_path / "new" / "q.json")[0]["status"] == "ok"


def test_without_scene_the_model_figures_are_left_out_with_a_note(tmp_path):
    """No scene option and no provenance: not the bundled default scene's figures."""
    f = tmp_path / "plain.tif"
    tifffile.imwrite(f, frame())
    res = run(["evaluate", f, "-o", tmp_path / "q.json"])
    assert res.exit_code == 0, res.output
    (row,) = strict(tmp_path / "q.json")
    assert row["status"] == "ok" and row["noise_output"] > 0
    for k in ("mtf_nyquist_x_before", "mtf_nyquist_y_before"):
        assert row.get(k) is None, k
    assert "no scene option" in row["note"] and "provenance" in row["note"]
    # a scene given on the command line gives them
    res = run(["evaluate", f, *SCENE_ARGS, "-o", tmp_path / "s.json"])
    assert res.exit_code == 0, res.output
    (row,) = strict(tmp_path / "s.json")
    assert 0 < row["mtf_nyquist_x_before"] < 1 and row["note"] == ""


def _pair(tmp_path):
    restored, blurred = tmp_path / "x_restored.tif", tmp_path / "x.tif"
    tifffile.imwrite(restored, frame(1))
    tifffile.imwrite(blurred, frame(2))
    return restored, blurred


def test_a_reference_with_nan_pixels_is_named_and_its_row_keeps_no_figures(tmp_path):
    restored, blurred = _pair(tmp_path)
    ref = tmp_path / "ref.tif"
    r = frame(3)
    r[3, 4] = np.nan
    tifffile.imwrite(ref, r)
    res = run(
        ["evaluate", restored, "--reference", ref, "--blurred", blurred, "-o", tmp_path / "q.json"]
    )
    assert res.exit_code == 1, res.output
    (row,) = strict(tmp_path / "q.json")
    assert row["status"] == "failed"
    assert row["error"].startswith(f"reference {ref} has 1 NaN pixel"), row["error"]
    assert row["reference"] == str(ref)
    # a failed row holds no figures (they used to stay beside the failure)
    assert not {"noise_output", "overshoot", "psnr"} & set(row), row


def test_a_constant_reference_is_named(tmp_path):
    restored, blurred = _pair(tmp_path)
    ref = tmp_path / "ref.tif"
    tifffile.imwrite(ref, np.full((32, 32), 0.5, np.float32))
    res = run(["evaluate", restored, "--reference", ref, "--blurred", blurred])
    assert res.exit_code == 1, res.output
    assert f"reference {ref} is constant (0.5)" in res.output
    assert "data_range" not in res.output


def test_a_reference_equal_to_the_blurred_input_has_no_isnr(tmp_path):
    restored, blurred = _pair(tmp_path)
    res = run(
        [
            "evaluate",
            restored,
            "--reference",
            blurred,
            "--blurred",
            blurred,
            "-o",
            tmp_path / "q.json",
        ]
    )
    assert res.exit_code == 0, res.output
    (row,) = strict(tmp_path / "q.json")
    assert row["status"] == "ok" and row["isnr"] is None and math.isfinite(row["psnr"])
    assert "ISNR undefined" in row["note"] and str(blurred) in row["note"]


def test_isnr_when_the_blurred_frame_is_the_reference():
    ref = np.zeros((4, 4))
    assert quality.isnr(ref, ref, ref + 0.1) == -math.inf
    assert math.isnan(quality.isnr(ref, ref, ref))
    big = np.zeros((16, 16))
    big[4:9, 4:9] = 1
    assert quality.with_reference(big, big + 0.1, big)["isnr"] is None
    bad = big.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="restored frame has 1 infinite pixel "):
        quality.with_reference(big, bad)


def test_names_with_glob_characters_find_their_reference(tmp_path):
    (tmp_path / "ref").mkdir()
    restored = tmp_path / "frame[1]_restored.tif"
    tifffile.imwrite(restored, frame(1))
    tifffile.imwrite(tmp_path / "ref" / "frame[1].tif", frame(3))
    res = run(["evaluate", restored, "--reference", tmp_path / "ref", "-o", tmp_path / "q.json"])
    assert res.exit_code == 0, res.output
    (row,) = strict(tmp_path / "q.json")
    assert row["reference"] == str(tmp_path / "ref" / "frame[1].tif") and row["psnr"] > 0
