"""Tests of dynmtf.mtf.scene: TOML scene files, per-frame overrides, trajectories, options."""

from __future__ import annotations

import math
import pickle
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dynmtf import mtf
from dynmtf.mtf.scene import SceneError, load_scene, options_table, scene_from_options

SAMPLES = Path(__file__).resolve().parents[1] / "samples" / "scenes"


def _scene(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


BASE = """
exposure_s = 2.0
[drift]
velocity_px_s = 12.0
angle_deg = 90.0
[[vibrations]]
amplitude_px = 8.0
frequency_hz = 1.0
phase_deg = 45.0
angle_deg = 30.0
[[vibrations]]
amplitude_px = 0.5
frequency_hz = 7.0
phase_rad = 1.5
[jitter]
sigma_px = 0.25
"""


def test_paper_scene():
    sf = load_scene(SAMPLES / "paper.toml")
    s = sf.for_frame("any.tif")
    assert s.model == mtf.Motion(1.0, mtf.Linear(12.0, 0.0), [mtf.Vibration(8.0, 1.0, 0.0, 0.0)])
    assert s.random_phase is False and s.frame == "any.tif"
    assert s.source == SAMPLES / "paper.toml"
    assert float(s.model.mtf(0.0)) == 1.0


def test_example_scene_shows_every_key():
    text = (SAMPLES / "example.toml").read_text()
    for key in (
        "description",
        "exposure_s",
        "[drift]",
        "velocity_px_s",
        "[[vibrations]]",
        "amplitude_px",
        "frequency_hz",
        "phase_deg",
        "phase_rad",
        "angle_deg",
        "[jitter]",
        "sigma_px",
        "[optics]",
        "f_number",
        "wavelength_um",
        "pixel_pitch_um",
        "[detector]",
        "fill_factor",
        "trajectory",
        "[frames.",
        '"random"',
        '"none"',
    ):
        assert key in text, key
    s = load_scene(SAMPLES / "example.toml").for_frame("frame_0002.tif")
    assert s.motion.exposure == 0.5 and s.motion.linear.velocity == 10.0


def test_valid_scene_units_converted(tmp_path):
    s = load_scene(_scene(tmp_path, BASE)).for_frame("f.tif")
    m = s.model
    assert isinstance(m, mtf.Motion) and m.exposure == 2.0
    assert m.linear.velocity == 12.0 and math.isclose(m.linear.angle, math.pi / 2)
    v0, v1 = m.vibrations
    assert (v0.amplitude, v0.frequency) == (8.0, 1.0)
    assert math.isclose(v0.phase, math.pi / 4) and math.isclose(v0.angle, math.pi / 6)
    assert v1.phase == 1.5 and v1.angle == 0.0
    assert m.jitter == mtf.Jitter(0.25, None)
    assert s.raw["drift"] == {"velocity_px_s": 12.0, "angle_deg": 90.0}
    assert s.provenance()["scene_table"]["exposure_s"] == 2.0


def test_random_phase_flag(tmp_path):
    path = _scene(
        tmp_path,
        """
        exposure_s = 1.0
        [[vibrations]]
        amplitude_px = 8.0
        frequency_hz = 1.0
        phase_deg = "random"
    """,
    )
    s = load_scene(path).for_frame("x.tif")
    assert s.random_phase is True
    assert s.model.vibrations[0].amplitude == 8.0
    assert s.provenance()["random_phase"] is True


def test_mixed_random_and_fixed_phase_is_an_error(tmp_path):
    path = _scene(
        tmp_path,
        """
        exposure_s = 1.0
        [[vibrations]]
        amplitude_px = 8.0
        frequency_hz = 1.0
        phase_deg = "random"
        [[vibrations]]
        amplitude_px = 1.0
        frequency_hz = 3.0
        phase_deg = 10.0
    """,
    )
    with pytest.raises(SceneError, match=r"vibrations\[1\]\.phase_deg = 10\.0: mixing"):
        load_scene(path)


@pytest.mark.parametrize(
    ("snippet", "pattern"),
    [
        ("exposure = 1.0", r"scene\.toml: exposure = 1\.0: unknown key.*did you mean 'exposure_s'"),
        (
            "[drift]\nvelocity = 12",
            r"scene\.toml: drift\.velocity = 12: unknown key.*velocity_px_s",
        ),
        ("[jitter]\nsigma_px = 1\nsigma_deg = 2", r"jitter\.sigma_deg = 2: unknown key"),
        ("[optics]\ntype = 'diffraction'\nsigma_px = 1", r"optics\.sigma_px = 1: unknown key"),
        ("[detector]\nfill = 0.5", r"detector\.fill = 0\.5: unknown key.*fill_factor"),
        ("colour = 'red'", r"colour = 'red': unknown key"),
    ],
)
def test_unknown_key(tmp_path, snippet, pattern):
    path = _scene(
        tmp_path, "exposure_s = 1.0\n" + snippet if "exposure =" not in snippet else snippet
    )
    with pytest.raises(SceneError, match=pattern) as ei:
        load_scene(path)
    assert ei.value.source == str(path)


@pytest.mark.parametrize(
    ("snippet", "pattern"),
    [
        ("exposure_s = 0", r"exposure_s = 0: must be > 0"),
        ("exposure_s = 'long'", r"exposure_s = 'long': must be a number"),
        ("exposure_s = true", r"exposure_s = True: must be a number"),
        ("exposure_s = nan", r"exposure_s = nan: must be finite"),
        (
            "exposure_s = 1\n[drift]\nvelocity_px_s = 'fast'",
            r"drift\.velocity_px_s = 'fast': must be a number",
        ),
        (
            "exposure_s = 1\n[[vibrations]]\namplitude_px = -1\nfrequency_hz = 1",
            r"vibrations\[0\]\.amplitude_px = -1: must be >= 0",
        ),
        (
            "exposure_s = 1\n[[vibrations]]\namplitude_px = 1\nfrequency_hz = 1\n"
            "phase_deg = 'often'",
            r"vibrations\[0\]\.phase_deg = 'often': must be a number or \"random\"",
        ),
        (
            "exposure_s = 1\n[drift]\nvelocity_px_s = 1\nangle_deg = 1\nangle_rad = 2",
            r"drift\.angle_rad = 2: give either angle_deg or angle_rad",
        ),
        (
            "exposure_s = 1\n[detector]\nfill_factor = 1.5",
            r"detector\.fill_factor = 1\.5: must be <= 1",
        ),
        ("exposure_s = 1\n[optics]\ntype = 'zernike'", r"optics\.type = 'zernike': must be one of"),
        ("exposure_s = 1\ndrift = 5", r"drift = 5: must be a table"),
        ("exposure_s = 1\nvibrations = 3", r"vibrations = 3: must be an array"),
        ("exposure_s = 1\njitter = 'maybe'", r"jitter = 'maybe': must be a table or \"none\""),
    ],
)
def test_bad_value(tmp_path, snippet, pattern):
    with pytest.raises(SceneError, match=pattern):
        load_scene(_scene(tmp_path, snippet))


@pytest.mark.parametrize(
    ("snippet", "pattern"),
    [
        ("[drift]\nvelocity_px_s = 1", r"scene\.toml: exposure_s: missing \(required\)"),
        ("exposure_s = 1\n[drift]\nangle_deg = 3", r"drift\.velocity_px_s: missing"),
        (
            "exposure_s = 1\n[[vibrations]]\namplitude_px = 3",
            r"vibrations\[0\]\.frequency_hz: missing",
        ),
        ("exposure_s = 1\n[jitter]\nangle_deg = 3", r"jitter\.sigma_px: missing"),
        ("exposure_s = 1\n[optics]\ntype = 'gaussian'", r"optics\.sigma_px: missing"),
        ("exposure_s = 1\n[optics]\nf_number = 4", r"optics\.type: missing"),
    ],
)
def test_missing_field(tmp_path, snippet, pattern):
    with pytest.raises(SceneError, match=pattern):
        load_scene(_scene(tmp_path, snippet))


def test_toml_syntax_error_and_missing_file(tmp_path):
    with pytest.raises(SceneError, match=r"scene\.toml: invalid TOML"):
        load_scene(_scene(tmp_path, "exposure_s = = 1"))
    with pytest.raises(SceneError, match=r"nope\.toml: no such scene file"):
        load_scene(tmp_path / "nope.toml")


def test_per_frame_overrides(tmp_path):
    path = _scene(
        tmp_path,
        BASE
        + """
        [frames."f_007.tif"]
        exposure_s = 0.5
        [frames."f_007.tif".drift]
        velocity_px_s = 3.0

        [frames."*_still.*"]
        drift = "none"
        jitter = "none"
        vibrations = []

        [frames."f_0*.tif"]
        [[frames."f_0*.tif".vibrations]]
        amplitude_px = 2.0
        frequency_hz = 5.0

        [frames."night/*.tif"]
        exposure_s = 4.0
    """,
    )
    sf = load_scene(path)
    base = sf.for_frame("other.tif").model
    assert base.exposure == 2.0 and len(base.vibrations) == 2
    # exact name, after the glob "f_0*.tif": drift merged key by key, vibrations replaced
    assert sf.patterns_for("dir/f_007.tif") == ["f_0*.tif", "f_007.tif"]
    m = sf.for_frame("dir/f_007.tif").model
    assert m.exposure == 0.5
    assert m.linear.velocity == 3.0 and math.isclose(m.linear.angle, math.pi / 2)
    assert m.vibrations == (mtf.Vibration(2.0, 5.0),)
    assert m.jitter == mtf.Jitter(0.25)
    still = sf.for_frame("a_still.png").model
    assert still.linear is None and still.vibrations == () and still.jitter is None
    assert sf.for_frame("night/x.tif").model.exposure == 4.0
    assert sf.for_frame("x.tif").model.exposure == 2.0  # "night/*" needs the directory
    # command-line options on top of the file
    s = sf.for_frame("f_007.tif", overrides=options_table(exposure=0.25))
    assert s.model.exposure == 0.25 and s.model.linear.velocity == 3.0


def test_bad_override_names_the_frames_table(tmp_path):
    path = _scene(
        tmp_path,
        BASE
        + """
        [frames."a.tif".drift]
        speed = 3.0
    """,
    )
    with pytest.raises(
        SceneError,
        match=r'scene\.toml: frames\."a\.tif"\.drift\.speed = 3\.0: '
        r"unknown key",
    ):
        load_scene(path)
    path = _scene(
        tmp_path,
        BASE
        + """
        [frames."b.tif"]
        exposure_s = -1
    """,
    )
    with pytest.raises(SceneError, match=r'frames\."b\.tif"\.exposure_s = -1: must be > 0'):
        load_scene(path)
    path = _scene(
        tmp_path,
        BASE
        + """
        [frames."c.tif".jitter]
        angle_deg = 10
    """,
    )
    sf = load_scene(path)  # jitter.sigma_px comes from the base
    assert math.isclose(sf.for_frame("c.tif").model.jitter.angle, math.radians(10))


def test_base_completed_by_overrides(tmp_path):
    path = _scene(
        tmp_path,
        """
        [drift]
        velocity_px_s = 5.0
        [frames."a.tif"]
        exposure_s = 1.0
        [frames."b.tif"]
        exposure_s = 3.0
    """,
    )
    sf = load_scene(path)
    assert sf.for_frame("b.tif").model.exposure == 3.0
    with pytest.raises(SceneError, match=r"exposure_s: missing"):
        sf.for_frame("c.tif")


def test_trajectory_csv(tmp_path):
    t = np.linspace(0.0, 0.5, 51)
    rows = "\n".join(f"{a},{12 * a},{8 * math.cos(2 * math.pi * a)}" for a in t)
    (tmp_path / "paths").mkdir()
    (tmp_path / "paths" / "p.csv").write_text("t,x,y\n" + rows + "\n")
    path = _scene(
        tmp_path,
        """
        trajectory = "paths/p.csv"
        exposure_s = 0.5
        [frames."late.tif"]
        trajectory = "none"
        exposure_s = 1.0
    """,
    )
    sf = load_scene(path)
    s = sf.for_frame("a.tif")
    assert isinstance(s.model, mtf.Trajectory) and s.model.exposure == 0.5
    np.testing.assert_allclose(s.model.x, 12 * t)
    assert isinstance(sf.for_frame("late.tif").model, mtf.Motion)


def test_trajectory_errors(tmp_path):
    (tmp_path / "p.csv").write_text("t,x,y\n0,0,0\n1,1,0\n")
    with pytest.raises(SceneError, match=r"exposure_s = 2\.0: differs from the trajectory"):
        load_scene(_scene(tmp_path, 'trajectory = "p.csv"\nexposure_s = 2.0'))
    with pytest.raises(SceneError, match=r"drift = .*cannot be combined with trajectory"):
        load_scene(_scene(tmp_path, 'trajectory = "p.csv"\n[drift]\nvelocity_px_s = 1'))
    (tmp_path / "bad.csv").write_text("t,x,y\n0,0,0\n1,oops,0\n")
    with pytest.raises(
        SceneError, match=r"scene\.toml: trajectory = 'bad\.csv': .*bad\.csv: line 3"
    ):
        load_scene(_scene(tmp_path, 'trajectory = "bad.csv"'))
    with pytest.raises(SceneError, match=r"trajectory = 'none\.csv': .*cannot read"):
        load_scene(_scene(tmp_path, 'trajectory = "none.csv"'))


def test_optics_and_detector(tmp_path):
    path = _scene(
        tmp_path,
        """
        exposure_s = 1.0
        [optics]
        type = "gaussian"
        sigma_px = 0.7
        [detector]
        fill_factor = 0.8
    """,
    )
    from dynmtf.mtf import system

    s = load_scene(path).for_frame("a.tif")
    assert isinstance(s.model, system.System)
    assert s.motion == mtf.Motion(1.0)
    assert s.model.optics == system.GaussianOptics(0.7)
    assert s.model.detector == system.Detector(0.8)


def test_scene_from_options():
    s = scene_from_options(
        exposure=1.0,
        velocity=12.0,
        drift_angle=90.0,
        vibration=["8,1", "0.5,6.5,30,45"],
        jitter="0.2,10",
    )
    m = s.model
    assert m.exposure == 1.0 and m.linear.velocity == 12.0
    assert math.isclose(m.linear.angle, math.pi / 2)
    assert m.vibrations[0] == mtf.Vibration(8.0, 1.0, 0.0, 0.0)
    assert math.isclose(m.vibrations[1].phase, math.radians(30))
    assert math.isclose(m.vibrations[1].angle, math.radians(45))
    assert math.isclose(m.jitter.angle, math.radians(10)) and m.jitter.sigma == 0.2
    assert s.random_phase is False and s.source is None
    r = scene_from_options(exposure=2.0, vibration=["8,1,random"])
    assert r.random_phase is True
    assert scene_from_options(exposure=0.1, jitter=0.3).model.jitter == mtf.Jitter(0.3)


@pytest.mark.parametrize(
    ("options", "pattern"),
    [
        ({"exposure": -1.0}, r"<options>: exposure_s \(--exposure\) = -1\.0: must be > 0"),
        ({"velocity": 3.0}, r"exposure_s \(--exposure\): missing"),
        ({"exposure": 1.0, "vibration": ["8"]}, r"--vibration = '8': expected 2 to 4"),
        ({"exposure": 1.0, "vibration": ["8,x"]}, r"--vibration = '8,x': frequency_hz must be"),
        (
            {"exposure": 1.0, "vibration": ["-8,1"]},
            r"vibrations\[0\]\.amplitude_px \(--vibration\) = -8\.0: must be >= 0",
        ),
        ({"exposure": 1.0, "f_number": 4.0, "optics_sigma": 1.0}, r"--optics-sigma.*not both"),
    ],
)
def test_scene_from_options_errors(options, pattern):
    with pytest.raises(SceneError, match=pattern):
        scene_from_options(**options)


def test_scene_error_is_a_value_error_and_picklable():
    e = SceneError("s.toml", "drift.velocity_px_s", "fast", "must be a number")
    assert isinstance(e, ValueError)
    assert (
        str(pickle.loads(pickle.dumps(e)))
        == str(e)
        == ("s.toml: drift.velocity_px_s = 'fast': must be a number")
    )
