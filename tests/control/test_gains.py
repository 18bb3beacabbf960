"""Gain validation: each rule of the paper refused with the field, the value and the rule."""

from __future__ import annotations

import pytest

from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import GainError, ScenarioError


def test_table1_defaults():
    g = SFSMCGains()
    assert (g.delta, g.alpha, g.r, g.beta) == (0.3, 0.7, 1.7, 1.9)
    assert (g.c1, g.c2, g.k1, g.k2, g.nu1, g.nu2, g.a0, g.a1) == (3, 3, 5, 5, 2.5, 0.5, 12, 2.2)


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("nu1", 1.0, "nu1 > 1"),
        ("nu2", 1.0, "0 < nu2 < 1"),
        ("nu2", 0.0, "0 < nu2 < 1"),
        ("beta", 0.9, "beta > 1"),
        ("delta", 0.4, "0 < delta < 1/e"),
        ("delta", 0.0, "0 < delta < 1/e"),
        ("alpha", 0.5, "alpha = 1 - delta"),
        ("r", 2.5, "1 < r < 2"),
        ("c1", -1.0, "c1 > 0"),
        ("k2", (5.0, 0.0), "k2 > 0"),
        ("a0", -1.0, "a0 >= 0"),
        ("switching", "sign", "unit, tanh"),
        ("rho_w", 0.0, "rho_w > 0"),
        ("beta", float("nan"), "finite"),
        ("k1", "5", "must be a number"),
    ],
)
def test_rule_breaking_gain_is_refused(field, value, rule):
    with pytest.raises(GainError) as error:
        SFSMCGains(**{field: value})
    assert field in str(error.value) and rule in str(error.value)


def test_per_joint_gains_expand_and_check_length():
    g = SFSMCGains(c1=[1.0, 2.0])
    assert g.vector("c1", 2).tolist() == [1.0, 2.0]
    assert g.vector("k1", 3).tolist() == [5.0, 5.0, 5.0]
    with pytest.raises(GainError, match="c1 has 2 entries but the robot has 6 joints"):
        g.check_joints(6)


def test_unknown_gain_key_lists_the_accepted_ones():
    with pytest.raises(ScenarioError, match=r"unknown key 'kappa'.*nu1"):
        SFSMCGains.from_mapping({"kappa": 1.0})
