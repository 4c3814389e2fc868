"""Tiled restoration equals the whole-frame one; a batch on a LocalCluster equals the local run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from dynmtf import mtf, restore
from dynmtf.cli.main import main
from dynmtf.io import read_frame, write_frame
from dynmtf.restore import tiles
from tests.cli_helpers import SCENE_ARGS, blurred, motion

BORDER = 20  # the frame's own border (not the seams) is where the boundary treatment differs


def test_tiled_equals_whole_frame_in_the_interior():
    img = blurred(256).astype(np.float32)
    m = motion()
    opts = {"cg_rtol": 1e-7}
    src = tiles.ArraySource(img)
    per, _fit = tiles.fixed_options(src, m, "wiener", opts)
    halo = tiles.halo_for(m, "wiener", options=per[0])
    assert max(halo) < 256 // 2  # tiles really read only part of the frame
    whole = restore.deconvolve(img, m, method="wiener", **opts)
    tiled, info = tiles.restore_tiled(
        img, m, "wiener", options=opts, tile=64, scheduler="threads", num_workers=2
    )
    assert info["ntiles"] == 16 and info["halo"] == list(halo)
    rng = float(whole.max() - whole.min())
    diff = np.abs(tiled - whole)[BORDER:-BORDER, BORDER:-BORDER] / rng
    assert diff.max() < 1e-4, diff.max()
    # the seams are included in that interior: check one explicitly
    assert np.abs(tiled - whole)[100:156, 60:68].max() / rng < 1e-4
    # a halo that is too small shows at the seams: the check can fail
    small, _ = tiles.restore_tiled(img, m, "wiener", per_channel=per, tile=64, halo=(2, 2))
    assert np.abs(small - whole)[BORDER:-BORDER, BORDER:-BORDER].max() / rng > 1e-3


def test_tiles_share_one_read_box_and_equal_the_whole_frame():
    """Every tile reads a box of one shape (shifted inwards at the frame's edge) and all
    share one transfer function; tiles with neighbours all round equal the frame too."""
    img = blurred(384).astype(np.float32)  # the moon crop: 255 x 250
    m = motion()
    opts = {"cg_rtol": 1e-7}
    per, _fit = tiles.fixed_options(tiles.ArraySource(img), m, "wiener", opts)
    halo = tiles.halo_for(m, "wiener", options=per[0])
    plan = tiles.plan_tiles(img.shape, 32, halo)
    boxes = [b for band in plan.bands() for b in band]
    assert {(b.read[1] - b.read[0], b.read[3] - b.read[2]) for b in boxes} == {plan.read_shape}
    inside = [b for b in boxes if b.read[0] > 0 and b.read[2] > 0 and b.read[1] < img.shape[0]]
    assert inside and all(b.read[3] < img.shape[1] for b in inside[:1])
    whole = restore.deconvolve(img, m, method="wiener", **opts)
    tiled, info = tiles.restore_tiled(img, m, "wiener", per_channel=per, tile=32, halo=halo)
    rng = float(whole.max() - whole.min())
    diff = np.abs(tiled - whole)[BORDER:-BORDER, BORDER:-BORDER] / rng
    assert diff.max() < 1e-4, diff.max()  # measured 2.6e-5
    t = info["timing"]
    assert t["restore"] > t["transforms"] > 0 and t["wall"] > 0 and t["threads"] >= 1


def test_a_failed_write_stops_the_run_with_its_error():
    class Broken:
        def __init__(self):
            self.bands = 0

        def write_rows(self, rows, y0):
            self.bands += 1
            raise OSError("disk full")

    img = blurred(128).astype(np.float32)
    sink = Broken()
    with pytest.raises(OSError, match="disk full"):
        tiles.restore_tiled(img, motion(), "wiener", tile=32, halo=(32, 32), sink=sink)
    assert sink.bands == 1  # the next band's write never started


def test_halo_axes_and_system_extent():
    """Two former bugs: the halo of an explicit OTF took both axes from its rows, and a
    System's optics were read from a field that does not exist (optics.sigma)."""
    from dynmtf.mtf.system import GaussianOptics, System

    otf = restore.otf_for(mtf.Motion(1.0, mtf.Linear(8.0)), (64, 300))
    want = (max(tiles.MIN_HALO, otf.shape[0] // 4), otf.shape[1] // 4)
    assert tiles.halo_for(otf, "rl") == want
    assert tiles.halo_for(otf.mean, "rl") == want  # the bare array: its half grid read right
    m = mtf.Motion(1.0, mtf.Linear(8.0))
    assert tiles._psf_size(System(m, GaussianOptics(3.0)))[0] >= 2 * 12 + 1  # 4 sigma each side
    assert tiles._psf_size(System(m, GaussianOptics(3.0)))[1] > tiles._psf_size(m)[1] + 20


def test_tiled_rl_matches_whole_frame_with_the_fitted_options():
    # fixed_options fits on a crop and fixes every per-image scalar (iterations, TV
    # weight, noise, intensity levels; no acceleration): then RL is a local operator
    img = blurred(192).astype(np.float32)
    m = motion()
    per, _fit = tiles.fixed_options(tiles.ArraySource(img), m, "rl", {}, fit_size=96)
    opts = per[0]
    assert opts["tv"] > 0 and opts["accelerate"] == "none" and len(opts["levels"]) == 3
    whole = restore.deconvolve(img, m, method="rl", **opts)
    tiled, _info = tiles.restore_tiled(img, m, "rl", per_channel=per, tile=64)
    rng = float(whole.max() - whole.min())
    assert np.abs(tiled - whole)[BORDER:-BORDER, BORDER:-BORDER].max() / rng < 1e-4
    # the Biggs-Andrews step is a per-image scalar: accelerated tiles differ from the frame
    accel = dict(opts, accelerate="biggs-andrews")
    whole_a = restore.deconvolve(img, m, method="rl", **accel)
    tiled_a, _ = tiles.restore_tiled(img, m, "rl", per_channel=[accel], tile=64)
    assert np.abs(tiled_a - whole_a)[BORDER:-BORDER, BORDER:-BORDER].max() / rng > 1e-4


def test_cli_tiled_streaming_equals_whole(tmp_path):
    src = tmp_path / "big.tif"
    write_frame(src, blurred(256), dtype=np.uint16, metadata={"ImageDescription": "big"})
    r1 = CliRunner().invoke(
        main,
        [
            "restore",
            str(src),
            *SCENE_ARGS,
            "-o",
            str(tmp_path / "w"),
            "--option",
            "cg_rtol=1e-7",
            "--no-preview",
        ],
    )
    r2 = CliRunner().invoke(
        main,
        [
            "restore",
            str(src),
            *SCENE_ARGS,
            "-o",
            str(tmp_path / "t"),
            "--option",
            "cg_rtol=1e-7",
            "--tile",
            "64",
            "--jobs",
            "2",
        ],
    )
    assert r1.exit_code == 0 and r2.exit_code == 0, r1.output + r2.output
    a = read_frame(tmp_path / "w" / "big_restored.tif")
    b = read_frame(tmp_path / "t" / "big_restored.tif")
    assert b.dtype == np.uint16 and b.metadata["ImageDescription"] == "big"
    d = np.abs(a.pixels - b.pixels)[BORDER:-BORDER, BORDER:-BORDER]
    assert d.max() <= 1.0 + 1e-4 * 65535  # 1e-4 of the range, plus rounding to 1 DN
    rec = json.loads((tmp_path / "t" / "report.json").read_text())["files"][0]
    assert rec["tiled"] is True and rec["ntiles"] == 16 and rec["status"] == "ok"
    assert rec["timing"]["wall"] > 0 and "16 tiles in" in r2.output  # the time split


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    d = tmp_path_factory.mktemp("in")
    for i in range(3):
        write_frame(d / f"g{i}.tif", blurred(96, seed=10 + i), dtype=np.uint16)
    return d


def test_local_cluster_batch_equals_local_run(tmp_path, three):
    base = ["restore", str(three), *SCENE_ARGS, "--no-preview"]
    r1 = CliRunner().invoke(main, [*base, "-o", str(tmp_path / "a")])
    r2 = CliRunner().invoke(
        main, [*base, "-o", str(tmp_path / "b"), "--scheduler", "local", "--jobs", "2"]
    )
    r3 = CliRunner().invoke(
        main,
        [*base, "-o", str(tmp_path / "c"), "--scheduler", "local", "--jobs", "2", "--tile", "48"],
    )
    r4 = CliRunner().invoke(main, [*base, "-o", str(tmp_path / "d"), "--tile", "48"])
    for r in (r1, r2, r3, r4):
        assert r.exit_code == 0, r.output
    for i in range(3):
        name = f"g{i}_restored.tif"
        a = read_frame(tmp_path / "a" / name).pixels
        b = read_frame(tmp_path / "b" / name).pixels
        np.testing.assert_allclose(b, a, atol=1.0)  # same outputs (to the last DN)
        c = read_frame(tmp_path / "c" / name).pixels
        d = read_frame(tmp_path / "d" / name).pixels
        np.testing.assert_allclose(c, d, atol=1.0)  # tiles on the cluster = tiles locally
    rep = json.loads((tmp_path / "b" / "report.json").read_text())
    assert rep["scheduler"] == "local" and rep["counts"]["ok"] == 3


def test_cluster_workers_share_their_hosts_cores():
    """Each worker's tasks get its host's cores over the threads all the host's workers
    run (the oversubscription of every worker using all cores made two slower than one)."""
    from dynmtf.restore.tiles import worker_budgets

    class Client:  # the two calls worker_budgets makes, for two hosts
        def scheduler_info(self):
            return {
                "workers": {
                    "a1": {"host": "a", "nthreads": 1},
                    "a2": {"host": "a", "nthreads": 1},
                    "b1": {"host": "b", "nthreads": 2},
                    "c1": {"host": "c", "nthreads": 8},
                }
            }

        def run(self, fn):
            return {"a1": 2, "a2": 2, "b1": 16, "c1": 4}

    assert worker_budgets(Client()) == {"a1": 1, "a2": 1, "b1": 8, "c1": 1}

    class AllWorkers(Client):  # a distributed that lists 5 workers unless asked for all
        def scheduler_info(self, n_workers=5):
            info = super().scheduler_info()
            assert n_workers == -1
            return info

    assert worker_budgets(AllWorkers()) == {"a1": 1, "a2": 1, "b1": 8, "c1": 1}

    class Lost(Client):
        def run(self, fn):
            raise OSError("worker lost")

    assert worker_budgets(Lost()) == {}  # no budget, not a failed frame


def test_tiles_on_a_cluster_run_within_the_budget():
    import os

    from distributed import Client, LocalCluster

    from dynmtf import mtf
    from dynmtf.restore import tiles

    g = np.random.default_rng(0).random((96, 130)).astype(np.float32)
    m = mtf.Motion(1.0, mtf.Linear(5.0))
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        out, info = tiles.restore_tiled(g, m, tile=64, scheduler=client)
    ref, _ = tiles.restore_tiled(g, m, tile=64, scheduler="synchronous")
    np.testing.assert_allclose(out, ref, atol=1e-5)
    assert info["timing"]["threads"] == max(1, (os.cpu_count() or 1) // 2)
