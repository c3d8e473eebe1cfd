"""``padhoi dataset report``: one table row per episode with its filter attributes, a non-blank frame strip per
episode up to the cap, the length histogram; no server needed (a static page)."""

from __future__ import annotations

from html.parser import HTMLParser

import numpy as np
from typer.testing import CliRunner


class _Rows(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.in_body, self.rows, self.images = False, [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tbody":
            self.in_body = True
        elif tag == "tr" and self.in_body:
            self.rows.append(a)
        elif tag == "img":
            self.images.append(a["src"])


def test_report_has_a_row_per_episode_and_strips(tmp_path, library_dir):
    import imageio.v2 as imageio
    from dataset_fixtures import make_record, run_shards_stage

    from padhoi.motion.record import write_records

    rng = np.random.default_rng(11)
    fakes = [
        make_record(rng, f"clip{i}", 60 + 10 * i, "box_000", source=s)
        for i, s in enumerate(["real", "sim", "sim"])
    ]
    write_records(tmp_path / "motions" / "records", fakes[:1])
    write_records(tmp_path / "refine" / "records", fakes[1:])
    store = tmp_path / "shards"
    run_shards_stage(
        store,
        {"motions": tmp_path / "motions", "refine": tmp_path / "refine", "objects": library_dir},
        {"motions": "a", "refine": "b", "objects": "c"},
    )
    from flows.cli import app

    res = CliRunner().invoke(
        app, ["dataset", "report", "--store", str(store), "--out", str(tmp_path / "rep"), "--max-strips", "2"]
    )
    assert res.exit_code == 0, res.output
    page = _Rows()
    page.feed((tmp_path / "rep" / "index.html").read_text())
    assert len(page.rows) == 3 and sorted(r["data-source"] for r in page.rows) == ["real", "sim", "sim"]
    strips = [s for s in page.images if s.startswith("strips/")]
    assert len(strips) == 2 and "lengths.png" in page.images
    for s in strips:
        img = imageio.imread(tmp_path / "rep" / s)
        assert img.shape[0] >= 100 and img.std() > 5  # a real picture, not a blank one
