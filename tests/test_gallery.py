"""The gallery's script runs (quick mode, small frames) and names the same cases and
figures as the committed gallery: it cannot go stale."""

from __future__ import annotations

import importlib.util

from tests.cli_helpers import ROOT


def test_the_gallery_script_writes_what_is_committed(tmp_path):
    path = ROOT / "docs/gallery/make_gallery.py"
    spec = importlib.util.spec_from_file_location("make_gallery", path)
    gallery = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gallery)
    texts = gallery.main(["--quick", "--out", str(tmp_path)])
    committed = (ROOT / "docs/gallery/index.md").read_text()
    assert (tmp_path / "index.md").read_text() == committed
    for slug, t in texts.items():
        assert (tmp_path / f"{slug}.png").stat().st_size > 10_000
        assert (ROOT / "docs/gallery" / f"{slug}.png").exists()
        joined = "\n".join(t)
        assert "PSNR restored" in joined and "the path in the exposure" in t, slug
        assert any(s.startswith("|H|, ") for s in t) and any(s.startswith("|H W|") for s in t)
    assert set(texts) == {"paper", "oblique-drift", "two-vibrations", "landsat"}
