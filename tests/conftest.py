"""Fixtures shared by several test modules."""

import pytest

from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.train import PPOSettings, make_model


@pytest.fixture(scope="module")
def policy_zips(tmp_path_factory):
    """A small seeded SNN (C = 5) and ANN, saved as SB3 zips (untrained, random weights)."""
    folder = tmp_path_factory.mktemp("policies")
    settings = PPOSettings(n_envs=4, n_steps=32, batch_size=64, n_epochs=1)
    paths = {}
    for kind in ("snn", "ann"):
        model = make_model(kind, 5, QuadVecEnv(4, seed=0), 0, settings)
        paths[kind] = folder / f"{kind}.zip"
        model.save(paths[kind])
    return paths
