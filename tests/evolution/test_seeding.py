import pytest

from evorl_deap.evolution.seeding import derive_seed


def test_same_coordinates_same_seed():
    assert derive_seed(7, 3, 11) == derive_seed(7, 3, 11)


def test_distinct_coordinates_distinct_seeds():
    seeds = {derive_seed(1, g, i) for g in range(20) for i in range(30)}
    assert len(seeds) == 600
    assert derive_seed(1, 2) != derive_seed(2, 1)


def test_seed_fits_63_bits():
    assert all(0 <= derive_seed(s, 1) < 2**63 for s in range(50))


@pytest.mark.parametrize("coords", [(-1,), (1.5,), (0, -3)])
def test_bad_coordinates(coords):
    with pytest.raises(ValueError, match="non-negative integers"):
        derive_seed(*coords)
