"""Regenerate the bundled demo frame deterministically.

    python samples/demo/make_demo.py

Writes ``cli/data/moon_blurred.tif`` (the frame ``dynmtf restore`` restores
without arguments), ``cli/data/moon_sharp.tif`` (its sharp reference, for
``dynmtf evaluate``), copies of both in ``samples/demo/``, and
``cli/data/paper.toml`` (a copy of ``samples/scenes/paper.toml``).

The frame is scikit-image's ``moon`` (512 x 512, offline) taken as the fine
canvas of :func:`dynmtf.restore.simulate` (oversample 2) and blurred by the paper's
scene (drift 12 px/s + vibration 8 px at 1 Hz, te = 1 s), with Poisson noise
(2000 electrons at full scale, seed 0), saved as a 16-bit TIFF.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    from dynmtf import restore
    from dynmtf.mtf.scene import load_scene
    from dynmtf.io import write_frame

    scene = load_scene(ROOT / "samples/scenes/paper.toml").for_frame(None)
    sim = restore.simulate(restore.images.moon(), scene.model, oversample=2, photons=2000.0,
                           seed=0)
    scale = 65535.0
    prov = {"tool": "samples/demo/make_demo.py", "scene": scene.provenance(),
            "simulate": {"canvas": "skimage.data.moon", "oversample": 2, "photons": 2000.0,
                         "seed": 0}}
    data = ROOT / "cli/data"
    data.mkdir(exist_ok=True)
    for name, pix in (("moon_blurred.tif", sim.blurred), ("moon_sharp.tif", sim.sharp)):
        write_frame(data / name, np.clip(pix, 0, 1) * scale, dtype=np.uint16,
                    provenance=prov, overwrite=True, compression="zip",
                    metadata={"ImageDescription": f"dynmtf demo: {name}"})
        shutil.copyfile(data / name, ROOT / "samples/demo" / name)
    shutil.copyfile(ROOT / "samples/scenes/paper.toml", data / "paper.toml")
    print(f"wrote {data / 'moon_blurred.tif'} {sim.blurred.shape}, noise sigma "
          f"{sim.noise_sigma * scale:.1f} DN")


if __name__ == "__main__":
    main()
