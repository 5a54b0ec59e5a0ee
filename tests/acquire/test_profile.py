"""Setpoint profiles in setup files: validated against the limits (running them: test_lab.py)."""

from pathlib import Path

import pytest

from fpse_lab.errors import UserError
from fpse_lab.setupfile import parse_setup

CONFIG2 = Path(__file__).parents[2] / "configs" / "config2.yaml"


def test_profile_in_the_setup_file_is_validated_against_limits():
    text = CONFIG2.read_text() + "\nprofile:\n  - {step: ramp, to_c: 500, rate_c_per_min: 10}\n"
    with pytest.raises(UserError, match=r"profile.0.to_c: .*500 C is outside \[0, 345\] C \(tec.limits, and setpoint_margin_c"):
        parse_setup(text, "x.yaml")
    text = CONFIG2.read_text() + "\nprofile:\n  - {step: sweep, temperatures_c: '100:400:4'}\n"
    with pytest.raises(UserError, match=r"profile.0.temperatures_c: .*400 C is outside \[0, 345\] C"):
        parse_setup(text, "x.yaml")
    text = CONFIG2.read_text() + "\nprofile:\n  - {step: ramp, to_c: 346, rate_c_per_min: 10}\n"  # inside the margin
    with pytest.raises(UserError, match="setpoint_margin_c"):
        parse_setup(text, "x.yaml")
    for bad in ("'100:315'", "'100:315:0'", "'a:b:3'", "[]"):
        with pytest.raises(UserError, match="profile.0"):
            parse_setup(CONFIG2.read_text() + f"\nprofile:\n  - {{step: sweep, temperatures_c: {bad}}}\n", "x.yaml")
    text = CONFIG2.read_text() + "\nprofile:\n  - {step: hover, seconds: 3}\n"
    with pytest.raises(UserError, match="profile.0"):
        parse_setup(text, "x.yaml")
