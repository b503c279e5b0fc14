"""Copy a full ``gimbal-sim reproduce`` run into ``docs/figures/`` and refresh the README's table.

Run: ``python experiments/update_docs.py RUN_DIR``. Every figure of the run
(reduced to a 256-colour palette, which keeps the noisy traces' PNGs small),
its ``summary.json`` and its ``summary.md`` (as ``reproduce-summary-full.md``)
go to ``docs/figures/``; the README's table between the ``reproduce-table``
markers is rebuilt from that ``summary.json``
(:func:`gimbal_sim.reproduce.summary.readme_table`), so the two cannot drift.
"""

import json
import shutil
import sys
from pathlib import Path

from PIL import Image

from gimbal_sim.reproduce.summary import readme_table

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "figures"
START, END = "<!-- reproduce-table:start -->\n", "<!-- reproduce-table:end -->\n"


def main(run: Path) -> None:
    doc = json.loads((run / "summary.json").read_text())
    if doc["configuration"]["quick"]:
        raise SystemExit(f"{run} is a --quick run; the docs show a full one")
    figures = [f for study in doc["studies"].values() for f in study["figures"]]
    # only the last reproduction's own figures: docs/figures holds others (the Bode plot)
    previous = DOCS / "summary.json"
    if previous.exists():
        for study in json.loads(previous.read_text())["studies"].values():
            for name in study["figures"]:
                (DOCS / name).unlink(missing_ok=True)
    for name in figures:
        with Image.open(run / name) as image:
            palette = image.convert("RGB").convert("P", palette=Image.Palette.ADAPTIVE)
            palette.save(DOCS / name, optimize=True)
    shutil.copyfile(run / "summary.json", DOCS / "summary.json")
    shutil.copyfile(run / "summary.md", DOCS / "reproduce-summary-full.md")
    readme = (ROOT / "README.md").read_text()
    head, rest = readme.split(START, 1)
    _, tail = rest.split(END, 1)
    (ROOT / "README.md").write_text(head + START + readme_table(doc) + END + tail)
    print(f"{len(figures)} figures, summary.json and the README table from {run}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
