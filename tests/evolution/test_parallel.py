import pickle

import pytest

from evorl_deap.evolution.parallel import ProcessMap, make_map


def square(x):
    return x * x


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_process_map_keeps_order(start_method):
    with ProcessMap(2, start_method) as pmap:
        assert pmap(square, range(7)) == [x * x for x in range(7)]


def test_make_map_serial_is_builtin_map():
    assert make_map(1) is map
    assert make_map(None) is map


def test_bad_workers():
    with pytest.raises(ValueError, match="workers"):
        ProcessMap(0)


def test_process_map_does_not_pickle():
    with ProcessMap(1) as pmap, pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(pmap)
