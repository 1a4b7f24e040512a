"""The wrist wrench the arm reports in simulation: a flange F/T sensor, or a CB3's estimate from
joint currents (``scenario.WrenchNoiseConfig`` holds the models and their sources).

The true value is the reaction at the ``gelsight_mount`` weld, less the sensor's own weight (the
tare a real sensor is zeroed with). The model then adds: a first-order lag behind it, a constant
offset drawn once per run, an offset that varies smoothly with the joint angles (a random
combination of their sines and cosines), a slow drift (two seeded sinusoids, the longer over
``drift_period_s``), and white noise, one draw per control tick (the rate the controller
reports at; the value holds between ticks). Inertial forces of the sensor during motion are not
removed, as on a real sensor. The pure functions are the model; ``WristWrenchSensor`` wires it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_crack.scenario import WrenchNoiseConfig

# The drift's two components: periods as shares of drift_period_s, weights of their amplitudes.
_DRIFT_PERIODS = np.array([1.0, 0.4])
_DRIFT_WEIGHTS = np.array([1.0, 0.5])
# Ticks of white noise drawn at once: 8 s at 125 Hz.
NOISE_BLOCK_TICKS = 1024


def external_wrench_W(F_reaction_Jc_W: np.ndarray, R_WC: np.ndarray, p_CCm: np.ndarray,
                      mass_kg: float, gravity_W: np.ndarray) -> np.ndarray:
    """Wrench [τ; f] the environment applies to sensor body C, about the mount point Jc (= C's
    origin here), expressed in the world; ``R_WC`` C's orientation (3×3).

    ``F_reaction_Jc_W`` is the plant's reaction-force output for the weld, as its coefficients
    [τ; f]. Drake 1.51 reports there the spatial force C exerts through the weld (a hanging
    sensor at rest reads −m·g; a test pins this sign), so C's static balance,
    −F_reaction + F_gravity + F_external = 0, gives F_external = F_reaction − F_gravity. Plain
    arrays, no binding calls: it runs every control tick."""
    f_gravity = mass_kg * gravity_W
    p = R_WC @ p_CCm
    tau_gravity = np.array([p[1] * f_gravity[2] - p[2] * f_gravity[1],
                            p[2] * f_gravity[0] - p[0] * f_gravity[2],
                            p[0] * f_gravity[1] - p[1] * f_gravity[0]])
    return np.concatenate([F_reaction_Jc_W[:3] - tau_gravity,
                           F_reaction_Jc_W[3:] - f_gravity])


class EstimateErrors:
    """The seeded, deterministic offsets of one run's wrench (forces only, N)."""

    def __init__(self, model: WrenchNoiseConfig, seed: int):
        rng = np.random.default_rng([seed, 5])
        self.constant_N = np.random.default_rng([seed, 4]).normal(0.0, model.offset_sigma_N, 3)
        # Each force component a combination of the 12 sines and cosines of the joint angles,
        # scaled so that it varies with σ pose_offset_sigma_N over random configurations.
        self._pose = rng.normal(0.0, 1.0, (3, 12)) * (model.pose_offset_sigma_N / np.sqrt(6.0))
        weights = _DRIFT_WEIGHTS * model.drift_sigma_N * np.sqrt(2.0 / np.sum(_DRIFT_WEIGHTS**2))
        self._drift_amplitude = rng.normal(0.0, 1.0, (3, 2)) * weights
        self._drift_omega = 2.0 * np.pi / (model.drift_period_s * _DRIFT_PERIODS)
        self._drift_phase = rng.uniform(0.0, 2.0 * np.pi, (3, 2))

    def pose_offset_N(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        return self._pose @ np.concatenate([np.sin(q), np.cos(q)])

    def drift_N(self, t: float) -> np.ndarray:
        return np.sum(self._drift_amplitude * np.sin(self._drift_omega * t + self._drift_phase),
                      axis=1)


class TickNoise:
    """White Gaussian noise (σ 1, ``width`` components) per control tick, the same for a tick
    whatever order ticks are asked in: drawn ``NOISE_BLOCK_TICKS`` ticks at a time from a
    generator seeded by (seed, stream, block) — one generator per block, not per tick."""

    def __init__(self, seed: int, stream: int, width: int):
        self._seed, self._stream, self._width = seed, stream, width
        self._block, self._values = -1, np.zeros((0, width))

    def at(self, tick: int) -> np.ndarray:
        block, row = divmod(int(tick), NOISE_BLOCK_TICKS)
        if block != self._block:
            self._values = np.random.default_rng([self._seed, self._stream, block]).normal(
                0.0, 1.0, (NOISE_BLOCK_TICKS, self._width))
            self._block = block
        return self._values[row]


def lag_step(lagged: np.ndarray, true: np.ndarray, dt_s: float, lag_s: float) -> np.ndarray:
    """One step of a first-order lag of time constant ``lag_s`` (0: none) over ``dt_s``."""
    if lag_s <= 0.0:
        return np.array(true, float)
    return lagged + (1.0 - np.exp(-dt_s / lag_s)) * (np.asarray(true, float) - lagged)


class WristWrenchSensor(LeafSystem):
    """Inputs ``reaction_forces`` and ``body_poses`` (the plant's) and ``q`` (the arm's 6 joint
    angles, rad). Output ``wrench_W`` (6): [τ (N·m); f (N)] that the environment applies to the
    GelSight, about its mount point (the flange origin up to the mount error), in the world frame
    (the UR controller reports TCP force in its base frame, which our world coincides with in
    orientation), with the errors of ``model`` (the arm's ``wrench_model``: a preset's values);
    ``true_wrench_W`` without them (for evaluation).
    State: the lagged true wrench, updated every ``period_s`` (the control period, at which the
    controller reports it)."""

    def __init__(self, plant, mount_joint, sensor_body, model: WrenchNoiseConfig, seed: int,
                 period_s: float):
        super().__init__()
        self._model = model
        self._joint_index = int(mount_joint.index())
        self._body_index = int(sensor_body.index())
        self._p_CCm = sensor_body.default_com()
        self._mass = sensor_body.default_mass()
        self._gravity = plant.gravity_field().gravity_vector()
        self._period_s = float(period_s)
        self._errors = EstimateErrors(self._model, seed)
        self._noise = TickNoise(seed, 3, 6)
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate())
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._q = self.DeclareVectorInputPort("q", 6)
        self._lagged = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period_s, 0.0, self._update_lag)
        self.DeclareVectorOutputPort("wrench_W", BasicVector(6), self._calc_wrench)
        self._true_port = self.DeclareVectorOutputPort(
            "true_wrench_W", BasicVector(6),
            lambda context, out: out.SetFromVector(self._true(context)))
        self._sigma = np.r_[np.full(3, model.torque_sigma_Nm), np.full(3, model.force_sigma_N)]

    def _true(self, context) -> np.ndarray:
        F = self._reaction.Eval(context)[self._joint_index]
        X_WC = self._poses.Eval(context)[self._body_index]
        return external_wrench_W(F.get_coeffs(), X_WC.rotation().matrix(), self._p_CCm,
                                    self._mass, self._gravity)

    def _update_lag(self, context, discrete_state) -> None:
        lagged = context.get_discrete_state(self._lagged).get_value()
        discrete_state.get_mutable_vector(self._lagged).SetFromVector(
            lag_step(lagged, self._true_port.Eval(context), self._period_s, self._model.lag_s))

    def _calc_wrench(self, context, output) -> None:
        m, t = self._model, context.get_time()
        wrench = (np.array(context.get_discrete_state(self._lagged).get_value())
                  if m.lag_s > 0.0 else np.array(self._true_port.Eval(context)))
        # The tick this time belongs to (the value holds between ticks); 1e-6 absorbs rounding.
        wrench += self._sigma * self._noise.at(np.floor(t / self._period_s + 1e-6))
        wrench[3:] += (self._errors.constant_N + self._errors.pose_offset_N(self._q.Eval(context))
                       + self._errors.drift_N(t))
        output.SetFromVector(wrench)
