"""The physical tier's settle time follows the slowest mechanical pole, also for a finger that
is overdamped while it unbends (model/mechanics.py: mechanical_decay_time,
physical_settle_time)."""

from __future__ import annotations

import numpy as np
import pytest

from softtwin.config import load_config
from softtwin.model.mechanics import (
    PhysicalArrays,
    mechanical_decay_time,
    physical_settle_time,
)


@pytest.mark.parametrize(
    ("j", "c", "k"),
    [(1.2e-4, 1.2e-3, 0.034), (1.2e-4, 4.0e-3, 0.034), (1.2e-4, 0.08, 0.034), (1e-3, 2.0, 5.0)],
)
def test_decay_time_is_the_slowest_root_of_the_characteristic_polynomial(j, c, k):
    roots = np.roots([j, c, k])
    want = 1.0 / np.min(-roots.real)
    assert mechanical_decay_time(j, c, k) == pytest.approx(want, rel=1e-9)


def test_settle_time_grows_with_the_unbending_damping():
    cfg = load_config("pneumatic")
    base = PhysicalArrays.from_config(cfg)
    c = base.col
    j, k = float(c("inertia")[0]), float(c("stiffness")[0])
    critical = 2.0 * np.sqrt(j * k)
    heavy = PhysicalArrays.from_config(
        cfg.with_updates(
            {"physical.mechanics.unbending_damping": 40.0 * critical}  # zeta_u = 20, as fitted
        )
    )
    slow = mechanical_decay_time(j, 40.0 * critical, k)
    # the overdamped finger creeps back over about c / k: ten of those (capped at 60 s)
    assert slow == pytest.approx(40.0 * critical / k, rel=0.01)
    assert physical_settle_time(heavy) >= min(10.0 * slow, 60.0) * (1 - 1e-12)
    assert physical_settle_time(heavy) > physical_settle_time(base)
