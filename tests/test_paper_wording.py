"""Nothing in the repository calls one of our RL settings the paper's: the paper states no RL
hyperparameter (no epsilon, learning rate, network), only evolutionary settings."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TEXTS = [ROOT / "README.md", ROOT / "CHANGELOG.md",
         *sorted((ROOT / "evorl_deap").rglob("*.py")), *sorted((ROOT / "docs").rglob("*.rst")),
         *sorted((ROOT / "docs").rglob("*.md")), *sorted((ROOT / "examples").glob("*.py")),
         *sorted((ROOT / "benchmarks").glob("*.py"))]

#: Phrases that attribute an exploration setting to the paper.
CLAIMS = [
    r"the paper'?s (constant )?(epsilon|exploration)",
    r"paper'?s epsilon",
    r"epsilon[^.;]{0,30}\(the paper'?s?\)",
    r"\"constant\"`` \(the paper",
    r"``\"constant\"``: the paper'?s",
]


def _normalised(path: Path) -> str:
    return re.sub(r"\s+", " ", path.read_text(encoding="utf-8")).lower()


@pytest.mark.parametrize("path", TEXTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_rl_setting_is_called_the_papers(path):
    text = _normalised(path)
    for claim in CLAIMS:
        found = re.search(claim, text)
        assert found is None, f"{path.name}: '{found.group(0)}'"


def test_the_paper_preset_says_what_is_ours():
    from evorl_deap.evolution import toolbox

    for doc in (toolbox.__doc__, toolbox.Preset.__doc__):
        doc = re.sub(r"\s+", " ", doc)
        assert "paper's evolutionary settings" in doc or "Every evolutionary setting" in doc
        assert "ours" in doc
