"""Fallback intersphinx inventories, so that the docs link to DEAP, gymnasium, numpy and torch
even when the build has no network.

``conf.py`` lists each project's own ``objects.inv`` first and the file written here second:
online, Sphinx uses the project's full inventory; offline, it falls back to these entries
(the names our signatures and pages refer to) without a warning.
"""

from __future__ import annotations

import zlib
from pathlib import Path

#: project -> (documentation root, {object name: (role, page and anchor)})
PROJECTS: dict[str, tuple[str, dict[str, tuple[str, str]]]] = {
    "deap": ("https://deap.readthedocs.io/en/master/", {
        "deap.base.Toolbox": ("py:class", "api/base.html#$"),
        "deap.base.Fitness": ("py:class", "api/base.html#$"),
        "deap.creator": ("py:module", "api/creator.html#module-$"),
        "deap.gp.PrimitiveTree": ("py:class", "api/gp.html#$"),
        "deap.gp.PrimitiveSetTyped": ("py:class", "api/gp.html#$"),
        "deap.gp.genHalfAndHalf": ("py:function", "api/gp.html#$"),
        "deap.tools.Logbook": ("py:class", "api/tools.html#$"),
        "deap.tools.Statistics": ("py:class", "api/tools.html#$"),
        "deap.tools.MultiStatistics": ("py:class", "api/tools.html#$"),
        "deap.tools.HallOfFame": ("py:class", "api/tools.html#$"),
        "deap.tools.ParetoFront": ("py:class", "api/tools.html#$"),
        "deap.algorithms.eaSimple": ("py:function", "api/algo.html#$"),
        "deap.algorithms.eaMuPlusLambda": ("py:function", "api/algo.html#$"),
        "deap.algorithms.eaMuCommaLambda": ("py:function", "api/algo.html#$"),
        "deap.algorithms.varOr": ("py:function", "api/algo.html#$"),
        "deap.algorithms.varAnd": ("py:function", "api/algo.html#$"),
    }),
    "gymnasium": ("https://gymnasium.farama.org/", {
        "gymnasium.Env": ("py:class", "api/env/#$"),
        "gymnasium.Wrapper": ("py:class", "api/wrappers/#$"),
        "gymnasium.Space": ("py:class", "api/spaces/#gymnasium.spaces.Space"),
        "gymnasium.spaces.Space": ("py:class", "api/spaces/#$"),
        "gymnasium.spaces.Box": ("py:class", "api/spaces/fundamental/#$"),
        "gymnasium.spaces.Discrete": ("py:class", "api/spaces/fundamental/#$"),
        "gymnasium.vector.VectorEnv": ("py:class", "api/vector/#$"),
        "gymnasium.wrappers.RecordVideo": ("py:class", "api/wrappers/misc_wrappers/#$"),
        "gymnasium.make": ("py:function", "api/registry/#$"),
    }),
    "numpy": ("https://numpy.org/doc/stable/", {
        "numpy.ndarray": ("py:class", "reference/generated/numpy.ndarray.html#$"),
        "numpy.random.Generator": ("py:class", "reference/random/generator.html#$"),
        "numpy.integer": ("py:class", "reference/arrays.scalars.html#$"),
    }),
    "torch": ("https://pytorch.org/docs/stable/", {
        "torch.Tensor": ("py:class", "tensors.html#$"),
        "torch.nn.Module": ("py:class", "generated/torch.nn.Module.html#$"),
        "torch.utils.tensorboard.writer.SummaryWriter": ("py:class", "tensorboard.html#$"),
    }),
}


def inventory_bytes(project: str) -> bytes:
    """The ``objects.inv`` (version 2) of ``project``'s fallback entries."""
    _, entries = PROJECTS[project]
    lines = "".join(f"{name} {role} 1 {uri} -\n" for name, (role, uri) in sorted(entries.items()))
    header = (f"# Sphinx inventory version 2\n# Project: {project}\n# Version: \n"
              f"# The remainder of this file is compressed using zlib.\n")
    return header.encode() + zlib.compress(lines.encode())


def intersphinx_mapping(folder: Path) -> dict[str, tuple[str, tuple]]:
    """Write the fallback inventories into ``folder`` and return ``intersphinx_mapping``."""
    folder.mkdir(parents=True, exist_ok=True)
    mapping = {}
    for project, (root, _) in PROJECTS.items():
        path = folder / f"{project}.inv"
        data = inventory_bytes(project)
        if not path.exists() or path.read_bytes() != data:
            path.write_bytes(data)
        mapping[project] = (root, (None, str(path)))
    return mapping
