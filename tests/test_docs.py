"""The documentation builds with warnings as errors, and its results page is real."""

from __future__ import annotations

import csv
import importlib
import re
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_docs_build_warning_free(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
         str(tmp_path / "html")],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    for page in ("index", "tutorial", "concepts", "compose", "ray", "cli", "api", "results",
                 "safety"):
        assert (tmp_path / "html" / f"{page}.html").exists()
    api = (tmp_path / "html" / "api.html").read_text()
    for name in ("make_toolbox", "ea_evorl", "RewardlessStates", "RunConfig", "load_policy"):
        assert name in api
    # intersphinx: the projects' own inventories online, the shipped fallback offline
    for root in ("https://deap.readthedocs.io/en/master/", "https://numpy.org/doc/stable/"):
        assert f'href="{root}' in api, root
    assert "min\\_" not in api and api.count("<strong>min_</strong>") == 1  # gen_bt's, once


PUBLIC_MODULES = ["evorl_deap", "evorl_deap.bt", "evorl_deap.envs", "evorl_deap.evolution",
                  "evorl_deap.learners", "evorl_deap.experiments", "evorl_deap.algorithms",
                  "evorl_deap.cli"]


def _resolve(target: str):
    parts = target.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(target)


def test_every_public_name_is_in_the_api_reference():
    text = (DOCS / "api.rst").read_text()
    targets = re.findall(r"^\.\. auto\w+:: (\S+)", text, flags=re.M)
    documented = {(t.rsplit(".", 1)[-1], id(_resolve(t))) for t in targets}
    missing = []
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            if (name, id(getattr(module, name))) not in documented:
                missing.append(f"{module_name}.{name}")
    assert not missing, f"not in docs/api.rst: {missing}"


def test_results_page_comes_from_a_real_run():
    results = DOCS / "results"
    text = (DOCS / "results.rst").read_text()
    assert "scale" in text and "trials" in text
    sections = [d for d in results.iterdir() if d.is_dir()]
    assert sections
    for section in sections:  # one report per section, each shown on the page
        assert f"results/{section.name}/" in text, f"{section.name} is not on the results page"
        tables = sorted(section.glob("table[0-9].csv"))
        assert tables, f"{section.name} has no table"
        for table in tables:
            with open(table) as f:
                rows = list(csv.DictReader(f))
            assert rows and all(int(r["n"]) >= 1 for r in rows if r["mean"])
        for png in section.glob("*.png"):
            assert f"results/{section.name}/{png.name}" in text, f"{png} is not shown"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        for gif in section.glob("*.gif"):
            assert f"results/{section.name}/{gif.name}" in text, f"{gif} is not shown"
            assert gif.read_bytes()[:6] == b"GIF89a"
