"""A static HTML report of a built dataset (``padhoi dataset report``): open ``index.html`` in a browser, no server.

``index.html``: the dataset's counts, an episode table (one row per episode: id, source, task, object, family,
split, frames, contact ratio, penetration, success) with a text filter and per-column selects (plain JavaScript,
in the page), a length histogram per source (``lengths.png``) and, for the first ``max_strips`` episodes, a frame
strip (``strips/<episode>.png``: 6 stick-figure frames with the object box, fixed camera framing the episode).
"""

from __future__ import annotations

import html
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.dataset.store import HOIDataStore

COLUMNS = (
    "episode",
    "episode_id",
    "source",
    "task",
    "object_id",
    "object_family",
    "split",
    "length",
    "contact_ratio",
    "penetration_m",
    "success",
)
FILTERS = ("source", "task", "object_family", "split")
STRIP_FRAMES = 6

_SCRIPT = """
function applyFilters() {
  const text = document.getElementById('q').value.toLowerCase();
  const sel = {};
  document.querySelectorAll('select[data-col]').forEach(s => { sel[s.dataset.col] = s.value; });
  let shown = 0;
  document.querySelectorAll('#episodes tbody tr').forEach(tr => {
    let ok = !text || tr.textContent.toLowerCase().includes(text);
    for (const [col, v] of Object.entries(sel)) { if (v && tr.dataset[col] !== v) ok = false; }
    tr.style.display = ok ? '' : 'none';
    if (ok) shown += 1;
  });
  document.getElementById('shown').textContent = shown;
}
"""


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _strip(ds: HOIDataStore, episode: int, row: dict[str, Any], path: Path) -> Path:
    """``STRIP_FRAMES`` frames of one episode side by side (stick figure + object box)."""
    from padhoi.geometry.rotations import matrix_to_quat
    from padhoi.viz.skeleton import render_skeleton_frames
    from padhoi.viz.video import write_strip

    arrays = ds.reader.read_episode(episode)
    t = len(arrays["joints"])
    pick = np.unique(np.linspace(0, t - 1, STRIP_FRAMES).round().astype(int))
    quat = matrix_to_quat(np.asarray(arrays["obj_rot"], np.float64)[pick])  # stored (T, 3, 3)
    half = None  # the object's box: the extent of its BPS surface points (basis + deltas, object frame)
    if ds.bps_basis is not None and row["object_id"] in ds.object_index:
        pts = ds.surface_points(row["object_id"])
        half = (pts.max(0) - pts.min(0)) / 2
    frames = render_skeleton_frames(
        np.asarray(arrays["joints"])[pick],
        "smpl22",
        obj_trans=np.asarray(arrays["obj_trans"])[pick],
        obj_rot=quat,
        obj_half_extents=half,
        contacts=np.asarray(arrays["contacts"])[pick, :2] > 0.5,
        size_px=200,
        follow=False,
    )
    return write_strip(frames, path)


def write_report(store: str | Path, out: str | Path, max_strips: int = 24) -> Path:
    """Write the report folder ``out`` for the dataset at ``store``; returns ``out/index.html``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = HOIDataStore(store)
    out = Path(out)
    (out / "strips").mkdir(parents=True, exist_ok=True)
    rows = ds.episodes.to_pylist()
    for i, row in enumerate(rows):
        row.setdefault("episode", i)
    fig, ax = plt.subplots(figsize=(6, 3))
    for src in sorted({r["source"] for r in rows}):
        ax.hist([r["length"] for r in rows if r["source"] == src], bins=20, alpha=0.6, label=src)
    ax.set(xlabel="frames", ylabel="episodes", title="episode lengths")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "lengths.png", dpi=90)
    plt.close(fig)
    strips = {}
    for i, row in enumerate(rows[:max_strips]):
        strips[i] = _strip(ds, i, row, out / "strips" / f"{i:05d}.png").name
    counts = {
        "episodes": len(rows),
        "frames": int(sum(r["length"] for r in rows)),
        **{
            f"{k}s": dict(sorted(Counter(str(r.get(k)) for r in rows).items()))
            for k in ("source", "task", "split")
        },
    }
    selects = "".join(
        f'<label>{c} <select data-col="{c}" onchange="applyFilters()"><option value="">all</option>'
        + "".join(f"<option>{html.escape(str(v))}</option>" for v in sorted({str(r.get(c)) for r in rows}))
        + "</select></label> "
        for c in FILTERS
    )
    head = "".join(f"<th>{c}</th>" for c in (*COLUMNS, "strip"))
    body = []
    for i, row in enumerate(rows):
        data = " ".join(f'data-{c}="{html.escape(str(row.get(c)))}"' for c in FILTERS)
        cells = "".join(f"<td>{html.escape(_fmt(row.get(c)))}</td>" for c in COLUMNS)
        img = f'<img src="strips/{strips[i]}" height="80" alt="episode {i}">' if i in strips else "–"
        body.append(f"<tr {data}>{cells}<td>{img}</td></tr>")
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>padhoi dataset {html.escape(Path(store).name[:12])}</title>
<style>body{{font-family:sans-serif;margin:1em}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;
padding:2px 6px;font-size:13px}} th{{background:#eee}}</style><script>{_SCRIPT}</script></head>
<body><h1>padhoi dataset</h1><p>{html.escape(str(store))}</p>
<pre id="counts">{html.escape(json.dumps(counts, indent=1))}</pre>
<img src="lengths.png" alt="episode lengths">
<p><input id="q" placeholder="filter rows" oninput="applyFilters()"> {selects}
<span id="shown">{len(rows)}</span> of {len(rows)} episodes shown</p>
<table id="episodes"><thead><tr>{head}</tr></thead><tbody>
{chr(10).join(body)}
</tbody></table></body></html>
"""
    index = out / "index.html"
    index.write_text(page)
    return index
