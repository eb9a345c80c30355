"""Stepping plants for the closed loop: a moving-average model sample by sample.

:class:`MAPlant` has the step interface of the physics plant
(:class:`gtawid.sim.physics.PhysicsPlant`): ``step(current, arc_length)`` applies the
absolute inputs (A, mm) over one sample interval and returns the outputs measured at its
end, ``[depression, width, back_width]`` (pixel_y, pixel_x, pixel_x; the MA models have no
back-side width, NaN), NaN before the first measurement (``paper.unmeasured_start``,
~10.5 s). The plant is an MA model (an experiment's individual model or the general
model, :func:`gtawid.sim.ma_plant.plant_model` for the paper's own), the disturbances of a
:class:`~gtawid.sim.scenarios.Scenario` act as in :func:`gtawid.sim.ma_plant.seam_effect`,
and the noise is white with the model's sigma (Table 2), drawn from the seed given (an int
or a ``numpy.random.SeedSequence``).
"""

from __future__ import annotations

import numpy as np

from gtawid import INPUTS, OUTPUTS
from gtawid.core.model import MAModel
from gtawid.errors import PlantError
from gtawid.io.paper import Paper
from gtawid.sim.ma_plant import seam_effect
from gtawid.sim.scenarios import Scenario

MEASURED = (*OUTPUTS, "back_width")
"""What a stepping plant returns each sample."""


def kernels(model: MAModel) -> np.ndarray:
    """``g[o, c, m]``: the weight of input deviation ``u_c(k-m)`` in output ``o`` (outputs
    and inputs in the model's order), length the longest lag + 1."""
    outs = list(model.outputs.values())
    L = max(m.max_lag for m in outs) + 1
    g = np.zeros((len(outs), len(model.inputs), L))
    for o, m in enumerate(outs):
        for c, name in enumerate(model.inputs):
            h = m.channels[name].impulse_response()
            g[o, c, :h.size] = h
    return g


class MAPlant:
    """An MA model stepped one sample at a time (see the module docstring).

    Parameters
    ----------
    model : MAModel
        Outputs ``depression, width``; inputs ``current, arc_length``.
    paper : Paper
        Operating point, period, torch speed and ``unmeasured_start``.
    intercept : sequence of float, optional
        b0 per output (default the model's; required for a pooled model: its mean).
    scenario : Scenario, optional
        Disturbances along the seam.
    n_samples : int, default 200
        Samples the disturbances and the noise are drawn for.
    seed : int or SeedSequence, optional
        Noise seed.
    noise : bool, default True
        White Gaussian noise with the model's sigma per output.
    """

    def __init__(self, model: MAModel, paper: Paper, *, intercept=None,
                 scenario: Scenario | None = None, n_samples: int = 200, seed=None,
                 noise: bool = True) -> None:
        if tuple(model.output_names) != OUTPUTS or tuple(model.inputs) != INPUTS:
            raise PlantError(f"the plant model must have outputs {list(OUTPUTS)} and inputs "
                             f"{list(INPUTS)}; got {list(model.output_names)}, "
                             f"{list(model.inputs)}")
        self.period = paper.period
        self.n_samples = int(n_samples)
        self._g = kernels(model)
        if intercept is None:
            intercept = [m.intercept_for(None) if isinstance(m.intercept, (int, float))
                         else float(np.mean(list(m.intercept.values())))
                         for m in model.outputs.values()]
        self.intercept = np.asarray(intercept, float)
        self._op = np.array([paper.operating_point[i] for i in INPUTS])
        n = self.n_samples + 1
        t = np.arange(n) * paper.period
        self._t = t
        self._measured = t >= paper.unmeasured_start - 1e-9 * paper.period
        self.shift = np.zeros((len(OUTPUTS), n))
        self.scale = np.ones((len(OUTPUTS), n))
        self.input_offset = np.zeros((len(INPUTS), n))
        for d in (scenario.disturbances if scenario is not None else ()):
            if d.adds_to is not None:
                self.input_offset[INPUTS.index(d.adds_to)] += d.at(t)
            elif d.sensitivity is not None:
                eff = seam_effect(d.seam_profile(paper.torch_speed), t, paper.torch_speed)
                self.shift += eff.intercept_shift
                self.scale *= eff.gain_scale
        sigma = np.array([m.sigma or 0.0 for m in model.outputs.values()])
        self.sigma = sigma if noise else np.zeros_like(sigma)
        self._noise = (np.random.default_rng(seed).standard_normal((len(OUTPUTS), n))
                       * self.sigma[:, None])
        self.reset()

    def reset(self) -> None:
        """Back to the first sample, the operating point before it; the same noise."""
        self._u = np.zeros((len(INPUTS), self.n_samples + 1))
        self._k = 0
        self.clean = np.full((len(OUTPUTS), self.n_samples + 1), np.nan)

    def step(self, current: float, arc_length: float) -> np.ndarray:
        """Apply the inputs over one interval; the outputs at its end (NaN: not measured).

        Returns
        -------
        ndarray, shape (3,)
            depression (pixel_y), width (pixel_x), back_width (NaN for an MA plant).
        """
        k = self._k
        if k >= self.n_samples:
            raise PlantError(f"the plant was built for {self.n_samples} samples; step "
                             f"{k + 1} is past its end")
        self._u[:, k] = np.array([current, arc_length], float) - self._op \
            + self.input_offset[:, k]
        self._k = k = k + 1
        L = self._g.shape[2]
        lo = max(0, k - L + 1)
        hist = np.zeros((len(INPUTS), L))
        hist[:, L - (k + 1 - lo):] = self._u[:, lo:k + 1]   # u(k-L+1) .. u(k)
        dyn = np.einsum("ocm,cm->o", self._g, hist[:, ::-1])
        y = self.intercept + self.shift[:, k] + self.scale[:, k] * dyn
        self.clean[:, k] = y
        out = np.full(len(MEASURED), np.nan)
        if self._measured[k]:
            out[:len(OUTPUTS)] = y + self._noise[:, k]
        return out
