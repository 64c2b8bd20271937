"""Behaviour trees as DEAP primitive sets: the instinct half of Evo-RL.

Every node type is one row of :data:`NODE_TYPES`. Build a typed set with :func:`make_pset`,
grow trees with :func:`gen_bt`, vary them with :func:`cx_bt` / :func:`mut_bt`, read them back
from text with :func:`parse_bt` (never ``eval``), compile them with :func:`compile_bt` into an
:class:`Instinct` (a scalar and a batched tick), tick a population's instincts together with
:class:`PopulationInstinct`, and read them with :func:`render`.
"""

from evorl_deap.bt.compile import DecisionTable, Instinct, compile_bt, decode_tree
from evorl_deap.bt.generate import count_dead, gen_bt
from evorl_deap.bt.nodes import LEARN, NODE_TYPES, NodeType, Status, tick
from evorl_deap.bt.parse import parse_bt
from evorl_deap.bt.population import PopulationInstinct
from evorl_deap.bt.pset import (
    ALL_NODES,
    DEFAULT_NODES,
    Behaviour,
    BTSpec,
    Feature,
    get_spec,
    make_pset,
)
from evorl_deap.bt.render import render
from evorl_deap.bt.variation import MUTATIONS, cx_bt, mut_bt, tree_height

__all__ = [
    "ALL_NODES",
    "BTSpec",
    "Behaviour",
    "DEFAULT_NODES",
    "DecisionTable",
    "Feature",
    "Instinct",
    "LEARN",
    "MUTATIONS",
    "NODE_TYPES",
    "NodeType",
    "PopulationInstinct",
    "Status",
    "compile_bt",
    "count_dead",
    "cx_bt",
    "decode_tree",
    "gen_bt",
    "get_spec",
    "make_pset",
    "mut_bt",
    "parse_bt",
    "render",
    "tick",
    "tree_height",
]
