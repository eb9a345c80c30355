"""gtawid.control.controllers: the controller names and settings, and the control command's
refusal of a setting the chosen controller does not read (guards of the r1 review)."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from gtawid.cli import main
from gtawid.cli.control import SETTING_OPTIONS, control
from gtawid.control.controllers import (CONTROLLERS, GPC_VARIANTS, SETTING_USERS,
                                        make_controller)


def test_every_controller_setting_is_an_option_of_control():
    """The CLI refuses unread settings by their field (SETTING_USERS); a field without an
    option of the same (or SETTING_OPTIONS') name would never be refused."""
    params = {p.name for p in control.params}
    assert {SETTING_OPTIONS.get(f, f) for f in SETTING_USERS} <= params


def test_gpc_variants_are_the_controllers_but_pi():
    assert tuple(GPC_VARIANTS) + ("pi",) == CONTROLLERS


@pytest.mark.parametrize("args, option", [
    (["--controller", "pi", "--alpha", "0.5,0.5", "--t-filter", "0.5"], "--alpha"),
    (["--controller", "fixed", "--estimator", "rls"], "--estimator"),
    (["--controller", "adaptive-mimo", "--iterations", "3"], "--iterations"),
    (["--controller", "adaptive-decoupling", "--t-filter", "0.5"], "--t-filter"),
])
def test_unread_setting_refused_first_in_field_order(args, option):
    r = CliRunner().invoke(main, ["control", *args])
    assert r.exit_code == 2
    assert r.output.startswith(f"Error: {option} does nothing with --controller")


def test_make_controller_refuses_an_unknown_name():
    from gtawid.errors import ControlError

    with pytest.raises(ControlError, match="controller must be one of"):
        make_controller("dmc", None, None, sigma=None, period=0.5)


def test_fir_static_gain_is_the_models_sum_of_coefficients():
    """FIRModel.static_gain (the step responses' final values) against MAModel.static_gain
    (math.fsum of each channel's coefficients) on the paper's general model."""
    import numpy as np

    from gtawid.control.predictive import FIRModel
    from gtawid.io.paper import load_paper

    general = load_paper().general
    assert np.allclose(FIRModel.from_model(general).static_gain(), general.static_gain(),
                       rtol=1e-12, atol=0)
