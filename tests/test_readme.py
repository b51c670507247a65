"""The README's summary is the committed verdict's: every claim figure it quotes is the one notebook 08
computed (``results/08_open_choices/metrics.json``), and it says "partial" while the verdict does."""
import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLAIM = re.compile(r"under \((\w)\)(?: \[[^\]]*\])?: ([+-]\d+\.\d) points \[([+-]\d+\.\d), ([+-]\d+\.\d)\], "
                   r"p = (\d\.\d+) \([^)]*\): \*\*([a-z ]+)\*\*")


def test_the_readme_quotes_the_committed_verdict():
    headline = json.loads((REPO / "results/08_open_choices/metrics.json").read_text())["metrics"]["headline"]
    claim = next(line for line in headline if line.startswith("**The paper's claim**"))
    rows = CLAIM.findall(claim)
    assert {r[0] for r in rows} >= {"a", "f", "g"}, claim
    readme = " ".join((REPO / "README.md").read_text().split())  # line breaks as spaces
    first_screen = readme[: readme.index("## First steps")]
    for reading, diff, lo, hi, p, word in rows:
        quoted = f"**{word}** under ({reading}): {diff} points [{lo}, {hi}], p = {p}"
        assert quoted in first_screen, f"README's first screen should say {quoted!r}"
    partial = headline[0].startswith("**Status: partial.**")
    assert ("**partial**" in first_screen) == partial
