"""Parrot PCMD and gimbal mapping (signs from Parrot's arsdk-xml; Olympe is not installed)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from cinema_env.hardware.parrot import ParrotLink, gimbal_velocity_from_action, pcmd_from_action


def test_pcmd_is_percent_of_the_same_limits_with_yaw_clockwise() -> None:
    # action = [vz, roll, pitch, yaw rate, gimbal pitch rate, gimbal yaw rate]
    command = pcmd_from_action(np.array([0.25, 0.5, -0.3, 0.4, 0.0, 0.0]))
    # Roll right = +, pitch forward (nose down) = +, counter-clockwise yaw = -, climb = +.
    fields = (command.flag, command.roll, command.pitch, command.yaw, command.gaz)
    assert fields == (1, 50, -30, -40, 25)
    assert pcmd_from_action(np.array([2.0, -2.0, 0, 0, 0, 0])).gaz == 100
    assert pcmd_from_action(np.array([2.0, -2.0, 0, 0, 0, 0])).roll == -100


def test_gimbal_velocity_is_negated_into_parrot_up_and_right() -> None:
    pitch, yaw = gimbal_velocity_from_action(np.array([0, 0, 0, 0, 0.6, -0.2]))
    assert (pitch, yaw) == pytest.approx((-0.6, 0.2))


@pytest.mark.skipif(importlib.util.find_spec("olympe") is not None, reason="Olympe installed")
def test_parrot_link_without_olympe_says_how_to_install_it() -> None:
    with pytest.raises(ImportError, match="parrot-olympe"):
        ParrotLink("192.168.42.1")
