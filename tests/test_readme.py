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


RESETS = re.compile(r"under \((\w)\)(?: \[[^\]]*\])? ([+-]\d+\.\d) points \[([+-]\d+\.\d), ([+-]\d+\.\d)\], p = (\d\.\d+)")


def test_the_readme_quotes_the_committed_resets_per_reading():
    """The README's figures for HSP's resets given to DQN are the verdict's, under (a) and (g)."""
    headline = json.loads((REPO / "results/08_open_choices/metrics.json").read_text())["metrics"]["headline"]
    line = next(x for x in headline if x.startswith("**HSP's epsilon resets given to DQN"))
    rows = {r[0]: r[1:] for r in RESETS.findall(line)}
    readme = " ".join((REPO / "README.md").read_text().split())
    if "a" not in rows:  # the cell under (a) is not answered yet: the README must not quote a figure for it
        assert "There they *lower*" not in readme and "There they *raise*" not in readme
        return
    diff, lo, hi, p = rows["a"]
    word = "lower" if float(diff) < 0 else "raise"
    assert f"There they *{word}* DQN's greedy success, by {abs(float(diff)):.1f} points [{lo}, {hi}], p = {p}" in readme
    if "g" in rows:
        g = float(rows["g"][0])
        assert f"under (g) they {'raise' if g > 0 else 'lower'} it by {abs(g):.1f}" in readme


CHOICE = re.compile(r"(\S+), (dqn|hsp-dqn): variant - reference: ([+-]\d+\.\d) \[([+-]\d+\.\d), ([+-]\d+\.\d)\], "
                    r"p = (\d\.\d+) \((exact|Monte Carlo); n (\d+) / (\d+)\)")


def test_the_readme_quotes_only_the_answered_template_choice_lines_and_their_figures():
    """Each 16x16 template-choice line the verdict answers is quoted with its figures; none it does not answer."""
    headline = json.loads((REPO / "results/08_open_choices/metrics.json").read_text())["metrics"]["headline"]
    line = next(x for x in headline if x.startswith("**16x16 under the template's choices:**"))
    answered = {(v, algo): rest for v, algo, *rest in CHOICE.findall(line)}
    readme = " ".join((REPO / "README.md").read_text().split())
    for variant in ("eps_min=0.01", "init=keras", "rms_eps_in_sqrt=True"):
        quoted = f"({variant}) changes per-update-decay DQN's" in readme
        if (variant, "dqn") not in answered:
            assert not quoted, f"the README quotes {variant}'s DQN line, which the verdict does not answer"
            continue
        diff, lo, hi, p, kind, n, m = answered[(variant, "dqn")]
        assert f"({variant}) changes per-update-decay DQN's greedy success under (g) by {diff} points [{lo}, {hi}], " \
               f"p = {p} ({kind}; {n} against {m} seeds" in readme, f"the README should quote {variant}'s DQN line"


UNDER = re.compile(r"(\S+), hsp-dqn - dqn under the variant: ([+-]\d+\.\d) \[([+-]\d+\.\d), ([+-]\d+\.\d)\], "
                   r"p = (\d\.\d+) \((exact|Monte Carlo); n (\d+) / (\d+)\): the claim \*\*([a-z ]+)\*\*")


def test_the_readme_first_screen_gives_the_claim_under_each_answered_template_choice():
    """HSP-DQN minus DQN under each 16x16 template choice the verdict answers is on the README's first screen, with
    the verdict's word and figures; a choice it does not answer there is not given a figure."""
    headline = json.loads((REPO / "results/08_open_choices/metrics.json").read_text())["metrics"]["headline"]
    line = next(x for x in headline if x.startswith("**16x16 under the template's choices:**"))
    answered = {v: rest for v, *rest in UNDER.findall(line)}
    readme = " ".join((REPO / "README.md").read_text().split())
    first_screen = readme[: readme.index("## First steps")]
    for variant in ("eps_min=0.01", "init=keras", "rms_eps_in_sqrt=True"):
        if variant not in answered:
            assert f"({variant}): the claim" not in first_screen, f"{variant}: no claim figure before the verdict has one"
            continue
        diff, lo, hi, p, kind, n, m, word = answered[variant]
        assert f"({variant}): the claim **{word}**, {diff} points [{lo}, {hi}], p = {p} ({kind}; {n} against {m} " \
               "seeds)" in first_screen, f"the README's first screen should give the claim under {variant}"


def test_the_readme_first_screen_reads_the_claim_lines_together_as_the_verdict_does():
    headline = json.loads((REPO / "results/08_open_choices/metrics.json").read_text())["metrics"]["headline"]
    line = next((x for x in headline if x.startswith("**The claim lines together:**")), None)
    readme = " ".join((REPO / "README.md").read_text().split())
    first_screen = readme[: readme.index("## First steps")]
    if line is None:
        assert "Holm's correction" not in first_screen
        return
    k = re.search(r"testing all (\d+) at once \(family-wise 0\.05\), (.*)\.$", line)
    assert k, line
    assert f"Holm's correction for testing all {k.group(1)} claim lines at once (family-wise 0.05): {k.group(2)}." \
        in first_screen, "the README's first screen should read the claim lines together as the verdict does"
