import numpy as np
import pytest

from evorl_deap.envs import Binning, make_env, make_vec_env, plot_rewardless_mask
from evorl_deap.envs.plot import projected_share

pytest.importorskip("matplotlib")


def _hatched_cells(fig):
    (ax,) = [a for a in fig.axes if a.collections and a.get_title()]
    return sum(len(c.get_paths()) for c in ax.collections if c.get_hatch())


def test_mountaincar_figure_hatches_every_rewardless_bin(tmp_path):
    env = make_env("MountainCar-v0", 0.3, mask_seed=0)
    path = tmp_path / "mask.png"
    fig = plot_rewardless_mask(env, path=path, labels=("position", "velocity"))
    assert env.binning.n_bins == 256
    assert _hatched_cells(fig) == env.mask.sum() == 77
    assert path.stat().st_size > 1000 and path.read_bytes()[:4] == b"\x89PNG"
    assert "77 of 256" in fig.axes[0].get_title()


def test_sources_agree_vector_env_pair_and_binning_with_mask():
    vec = make_vec_env("MountainCar-v0", 2, 0.5, mask_seed=3)
    counts = {
        _hatched_cells(plot_rewardless_mask(vec)),
        _hatched_cells(plot_rewardless_mask((vec.binning, vec.mask))),
        _hatched_cells(plot_rewardless_mask(vec.binning, mask=vec.mask)),
    }
    assert counts == {128}


def test_projection_is_share_over_other_dims():
    b = Binning((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2, 3, 4))
    mask = np.zeros(b.n_bins, dtype=bool)
    grid = mask.reshape(b.shape)
    grid[1, 2, :] = True  # a full column behind cell (1, 2) of dims (0, 1)
    grid[0, 0, 0] = True  # a quarter of the bins behind cell (0, 0)
    share = projected_share(b, mask, (0, 1))
    assert share.shape == (2, 3)
    assert share[1, 2] == 1.0 and share[0, 0] == 0.25 and share.sum() == 1.25
    assert np.array_equal(projected_share(b, mask, (1, 0)), share.T)
    fig = plot_rewardless_mask(b, mask=mask, dims=(0, 1))
    assert _hatched_cells(fig) == 1 and len(fig.axes) == 2  # plot and colour bar


def test_draws_into_a_given_axes():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    env = make_env("CartPole-v1", 0.2, mask_seed=0)
    assert plot_rewardless_mask(env, dims=(2, 3), ax=ax) is fig


@pytest.mark.parametrize("dims", [(0, 0), (0, 4), (1,), "ab"])
def test_bad_dims(dims):
    env = make_env("CartPole-v1", 0.2, mask_seed=0)
    with pytest.raises(ValueError, match="dims"):
        plot_rewardless_mask(env, dims=dims)


def test_bad_sources():
    b = Binning((0.0,), (1.0,), (4,))
    with pytest.raises(ValueError, match="mask is required"):
        plot_rewardless_mask(b)
    with pytest.raises(ValueError, match="mask must have 4"):
        plot_rewardless_mask(b, mask=np.zeros(3, dtype=bool))
    with pytest.raises(TypeError, match="source"):
        plot_rewardless_mask(object())
