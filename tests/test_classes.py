"""classes.fit_class and classes.classify: the paper's camera hierarchy (section 3, Table 1)
recovered from ray sets, in random frames, noise-free and noisy."""

import numpy as np
import pytest

from gencam_cli import classes, plucker, simulate
from gencam_cli.errors import DegenerateError, InputError
from gencam_cli.rays import RaySet

#: simulate's class -> (classify's class, linear_complex flag)
EXPECTED = {name: (name, False) for name in classes.ALL_CLASSES}
EXPECTED["linear_complex"] = ("non_central", True)
EXPECTED["elliptic_congruence"] = ("non_central", True)


@pytest.mark.parametrize("name", simulate.CLASSES)
@pytest.mark.parametrize("seed", range(3))
def test_every_simulated_class_is_recognised(name, seed):
    rays, _ = simulate.simulate_rays(name, 300, seed=seed)
    result = classes.classify(rays)
    assert (result.name, result.linear_complex) == EXPECTED[name]
    assert (result.fit is None) == (result.name in classes.DEGENERATE_CLASSES)
