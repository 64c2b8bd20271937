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
