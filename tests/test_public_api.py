import subprocess
import sys
from pathlib import Path

import pytest

import evorl_deap

PUBLIC_NAMES = [
    "make_pset", "gen_bt", "compile_bt", "render", "cx_bt", "mut_bt", "mate", "mutate",
    "RewardlessStates", "make_env", "make_vec_env", "QLearner", "DQNLearner", "PPOLearner",
    "evaluate", "ea_evorl", "make_toolbox",
]


def test_the_documented_names_are_public():
    for name in PUBLIC_NAMES:
        assert name in evorl_deap.__all__, name
        assert getattr(evorl_deap, name) is not None


def test_all_is_importable():
    for name in evorl_deap.__all__:
        getattr(evorl_deap, name)


def test_learners_construct_with_no_arguments():
    for cls in (evorl_deap.QLearner, evorl_deap.DQNLearner, evorl_deap.PPOLearner):
        cls()



ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("torch", "matplotlib", "ray", "stable_baselines3", "tensorboard")


def _loaded_after(code: str) -> set[str]:
    """The heavy dependencies a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport sys\nprint(*(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    return set(out.stdout.split())


def test_importing_the_package_and_its_cli_loads_no_network_or_plotting_library():
    code = ("import evorl_deap, evorl_deap.cli, evorl_deap.experiments\n"
            "from evorl_deap.evolution.checkpoint import random_states\n"
            "assert set(random_states()) == {'python', 'numpy'}")
    assert _loaded_after(code) == set()


def test_the_network_stacks_are_listed_without_torch_and_load_it_on_first_use():
    listed = ("import evorl_deap.learners as L\n"
              "assert {'StackedDQN', 'StackedPPO'} <= set(dir(L)) & set(L.__all__)")
    assert _loaded_after(listed) == set()
    used = ("from evorl_deap.learners import StackedDQN, StackedPPO\n"
            "assert (StackedDQN.__name__, StackedPPO.__name__) == ('StackedDQN', 'StackedPPO')")
    assert _loaded_after(used) == {"torch"}


def test_an_unknown_learners_name_is_an_attribute_error():
    import evorl_deap.learners as learners

    with pytest.raises(AttributeError, match="no attribute 'StackedA2C'"):
        learners.StackedA2C  # noqa: B018
