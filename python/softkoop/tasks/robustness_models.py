"""The robustness suite's models and controllers: identification data, the identified model,
and the controller of each option.

Model-only data (the headline): task-agnostic open-loop runs from rest under random
piecewise-constant inputs (:func:`identification_data`). Plant-knowledge data (the
``local_data`` options, reported beside the headline and labelled so): ramps towards a task's
shot inputs u* (:func:`local_data`, as the main job's task-local banks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "CONTROLLERS",
    "IdentificationSettings",
    "adapt_figures",
    "identification_data",
    "identify_model",
    "bilinear_controller",
    "learnt_gain_controller",
    "local_velocity_controller",
    "local_data",
    "make_controller",
    "moving_outputs",
    "pod_controller",
    "pod_model",
    "path_controller",
    "path_local_data",
]

# "kinematic_path_qramp_direct_step": the step test of the filter's innovations
# (softkoop.step_detection.InnovationStepDetector options; the defaults)
STEP_DETECTION = True
_LSQ = dict(anti_windup="directional", projection="target")
_METRES = dict(_LSQ, metric_units="metres")
# what each direct variant adds to kinematic_path_qramp_direct_noise's controller
# (softkoop.kinematic_offset_free.KinematicOffsetFreeMPC's options)
_DIRECT_PATH_EXTRAS = {
    # the step test on the filter's innovations, which resets the output disturbance's
    # covariance at a detected step (``step_detection`` of softkoop.estimation.KalmanFilter)
    "kinematic_path_qramp_direct_step": dict(step_detection=STEP_DETECTION),
    # the integrator freezes only the inputs it would push further into their bound
    "kinematic_path_qramp_direct_antiwindup": dict(anti_windup="directional"),
    # that directional integrator projecting in the target's weights: with inputs held on a
    # bound its fixed point is the bounded least squares of the weighted error
    "kinematic_path_qramp_direct_lsq": _LSQ,
    # the filter restarts from the lift of the measured history (d̂ = 0) once the reference
    # ramp ends: the ramp's transient leaves d̂
    "kinematic_path_qramp_direct_restart": dict(restart_on_hold=True),
    # that restart with the integrator on the target's predicted error q_ref − q_s instead of
    # the measured one: a disturbance step's transient is left to d̂, not integrated
    "kinematic_path_qramp_direct_target_integral": dict(
        restart_on_hold=True, integrator_error="target"
    ),
    # the lsq controller whose target keeps its inputs inside the box of the path data's inputs
    # and the rest input, widened by TARGET_SUPPORT_MARGIN (softkoop.target_support): the local
    # model's gain is only known where its windows went
    "kinematic_path_qramp_direct_support": _LSQ,
    # the lsq controller whose metric weights count the position error in metres, as the
    # task's RMSE does
    "kinematic_path_qramp_direct_metres": _METRES,
    # the metres controller with the restart and the integrator on the target's predicted error
    "kinematic_path_qramp_direct_metres_target_integral": dict(
        _METRES, restart_on_hold=True, integrator_error="target"
    ),
    # the directional integrator projecting in the position error itself at the reference
    # (W = Jᵀ J in metres): the bounded least squares of the positions, the target's weights kept
    "kinematic_path_qramp_direct_positions": dict(
        anti_windup="directional", projection="positions"
    ),
    # the metres controller with the restart and the integrator on the measured error
    "kinematic_path_qramp_direct_metres_restart": dict(_METRES, restart_on_hold=True),
}
# the direct options: the path's identification of "kinematic_path_qramp", the task run ramped
# straight from rest to the reference along q; all but the first learn the sensor noise online
_DIRECT_PATH_OPTIONS = (
    "kinematic_path_qramp_direct",
    "kinematic_path_qramp_direct_noise",
    *_DIRECT_PATH_EXTRAS,
)

# "model_only": the headline; the others are options (``local_data*`` use plant knowledge).
# "kinematic" / "kinematic_metric": the model-only controller on kinematic coordinates
# (softkoop.model_only), unit weights / position-error weights at the task's reference;
# "kinematic_integral": kinematic_metric with the projected integrator in q (gain 0.01);
# "kinematic_guarded": that integrator on held references only, its gain scheduled by the
# target residual (the defaults of softkoop.model_only.model_only_controller);
# "kinematic_noise": kinematic_guarded learning the measurement noise online (noise_window 100);
# "kinematic_sensor_noise": the same noise learnt on the positions (third differences),
# V = V_residuals + J_κ Σ_y J_κᵀ (full);
# "kinematic_learnt": kinematic_metric whose target input comes from the steady-state gain
# learnt online (softkoop.steady_gain_learning), on held references; "kinematic_learnt_fast":
# the same with a faster output-disturbance walk (W_d 1e-3): the learnt target input does not
# depend on d̂, so a fast d̂ corrects the MPC's prediction without moving the target;
# "pod_modes": OffsetFreeMPC on a POD model of the moving outputs with the output disturbance on
# its modes (softkoop.pod_model; the grid's model-only controller, :func:`pod_controller`);
# "kinematic_path": kinematic_guarded on a local model of closed-loop identification rounds
# along a path of references from rest to the task's reference (softkoop.path_identification);
# "kinematic_local_velocity": kinematic_sensor_noise whose q model is re-identified online in
# velocity form from the loop's own samples (softkoop.local_velocity_model,
# :func:`local_velocity_controller`).
# "kinematic_path_prior": the same with each refit centred on the last accepted step's model
# (softkoop.prior_centred_fit, precision PATH_PRIOR_WEIGHT per pair) instead of the ridge;
# "kinematic_path_qramp": kinematic_path whose runs (and task run) ramp from rest along the
# kinematic coordinates instead of the positions (softkoop.path_approach.PathApproach ramp);
# "kinematic_path_qramp_direct": the same identification, the task run ramped straight from rest
# to the reference along q (no hold of the path's last shape first);
# "kinematic_path_qramp_direct_noise": that task run learning the sensor noise online as
# kinematic_sensor_noise does; the other direct variants: _DIRECT_PATH_EXTRAS above;
# "kinematic_bilinear": kinematic_sensor_noise on a bilinear model over q
# (softkoop.bilinear_offset_free, :func:`bilinear_controller`); "kinematic_bilinear_current":
# the same with the inputs multiplying the current coordinates only (bilinear_terms="current").
CONTROLLERS = (
    "model_only",
    "input_bias_model",
    "online_rls",
    "local_data",
    "local_data_input",
    "kinematic",
    "kinematic_metric",
    "kinematic_integral",
    "kinematic_guarded",
    "kinematic_noise",
    "kinematic_learnt",
    "kinematic_learnt_fast",
    "pod_modes",
    "kinematic_sensor_noise",
    "kinematic_path",
    "kinematic_local_velocity",
    "kinematic_path_prior",
    "kinematic_path_qramp",
    "kinematic_bilinear",
    "kinematic_bilinear_current",
    *_DIRECT_PATH_OPTIONS,
)

PATH_RIDGE = 1e-6  # the local model's ridge: a few short windows for many lifted states
# "kinematic_path_prior": the prior's precision relative to each regressor's variance over the
# windows: a direction with less than 1 % of the variance of the regressors it combines (the
# inputs off the feedback, excited only by the ±0.02 dither) keeps the last accepted model
PATH_PRIOR_WEIGHT = 1e-2
_NOISE_LEARNING_DIRECT_OPTIONS = _DIRECT_PATH_OPTIONS[1:]
PATH_OPTIONS = (
    "kinematic_path",
    "kinematic_path_prior",
    "kinematic_path_qramp",
    *_DIRECT_PATH_OPTIONS,
)
# the options whose path identification is another option's (same rounds, another task run)
PATH_IDENTIFICATION_OF = {option: "kinematic_path_qramp" for option in _DIRECT_PATH_OPTIONS}
# "kinematic_path_qramp_direct_support": the widening of the data's input box on each side
# (input units; the inputs span [-1, 1])
TARGET_SUPPORT_MARGIN = 0.1
_TARGET_SUPPORT_MARGINS = {"kinematic_path_qramp_direct_support": TARGET_SUPPORT_MARGIN}


@dataclass(frozen=True)
class IdentificationSettings:
    """The task-agnostic open-loop data and the EDMD model fitted to it.

    n_train : runs; n_steps : samples per run; amplitude : input amplitude (U[−a, a] per input);
    hold_s : hold of each piecewise-constant level [s]; delays, degree : the EDMD dictionary;
    w_d : the disturbance states' random-walk variance (scaled²) of the controller's filter.
    """

    n_train: int = 48
    n_steps: int = 300
    amplitude: float = 0.5
    hold_s: float = 0.5
    delays: int = 2
    degree: int = 1
    w_d: float = 1e-4

    @classmethod
    def for_system(cls, system: str, **overrides) -> "IdentificationSettings":
        """The defaults of ``system``: the arm's (above), or the grid's (24 runs of 3 s,
        amplitude 1, held 0.3 s, a static lift: delays 0, degree 1; the grid is stiff and
        settles within a few samples, so positions alone predict it)."""
        base = (
            cls()
            if system == "arm"
            else cls(n_train=24, n_steps=300, amplitude=1.0, hold_s=0.3, delays=0, degree=1)
        )
        return cls(**{**base.__dict__, **{k: v for k, v in overrides.items() if v is not None}})


def _with_last_input(U):
    """Per-run inputs padded to the outputs' length (the EDMD data layout: T + 1 rows)."""
    return [np.vstack([u, u[-1:]]) for u in U]


def identification_data(model, seed: int, settings: IdentificationSettings, threads: int):
    """Task-agnostic open-loop data ``(Ys, Us)`` (lists of (T + 1, p) and (T + 1, m)): random
    piecewise-constant inputs from rest, seeded by ``seed``."""
    import softkoop.rod as rod
    from softkoop.data.schedules import piecewise_constant

    rng = np.random.default_rng(1000 + seed)
    hold = max(1, int(round(settings.hold_s / model.sample_dt)))
    U = np.stack(
        [
            piecewise_constant(
                settings.n_steps,
                model.n_inputs,
                rng,
                hold_steps=hold,
                amplitude=settings.amplitude,
            )
            for _ in range(settings.n_train)
        ]
    )
    Y = np.asarray(rod.simulate_batch(model, U, threads=threads, progress=False).y)
    return list(Y), _with_last_input(U)


def local_data(
    model,
    u_star,
    seed: int,
    threads: int,
    *,
    n_traj: int = 32,
    duration_s: float = 2.0,
    amplitude: float = 0.05,
    hold_s: float = 0.2,
    end_scale=(0.8, 1.1),
):
    """Plant-knowledge data around a task (as the main job's task-local banks): ramps from rest
    to c·u* (c uniform in ``end_scale``) with ±``amplitude`` input steps held ``hold_s`` [s].
    NOT model-only: it uses the task's shot inputs ``u_star`` (m,)."""
    import softkoop.rod as rod

    rng = np.random.default_rng(9000 + seed)
    dt = float(model.sample_dt)
    n = int(round(duration_s / dt))
    hold = max(1, int(round(hold_s / dt)))
    U = np.empty((n_traj, n, model.n_inputs))
    for i in range(n_traj):
        ramp = np.minimum(1.0, np.arange(1, n + 1) / max(1, int(rng.uniform(0.3, 1.5) / dt)))
        levels = rng.uniform(-amplitude, amplitude, (int(np.ceil(n / hold)), model.n_inputs))
        U[i] = np.clip(
            rng.uniform(*end_scale) * ramp[:, None] * u_star[None]
            + np.repeat(levels, hold, axis=0)[:n],
            -1.0,
            1.0,
        )
    Y = np.asarray(rod.simulate_batch(model, U, threads=threads, progress=False).y)
    return list(Y), _with_last_input(U)


def identify_model(data, settings: IdentificationSettings, *, online: bool = False):
    """The fitted estimator of the controller's model on ``data`` = (Ys, Us): a batch
    :class:`softkoop.EDMD`, or with ``online`` an :class:`softkoop.OnlineEDMD` (forgetting
    0.995) whose RLS state the ``online_rls`` option keeps updating in the loop."""
    from softkoop import EDMD, OnlineEDMD

    if online:
        est = OnlineEDMD(
            delays=settings.delays, degree=settings.degree, forgetting=0.995, alpha=1e-6
        )
    else:
        est = EDMD(delays=settings.delays, degree=settings.degree)
    return est.fit(*data)


def moving_outputs(Ys) -> np.ndarray:
    """(p,) 1 on the output channels that move in the data, 0 on clamped ones."""
    from softkoop.pod_model import moving_channels

    return moving_channels(np.concatenate([np.asarray(y) for y in Ys], axis=0)).astype(float)


def _noise_settings(option: str) -> dict:
    """The online noise estimate of a kinematic option: none, per coordinate
    ("kinematic_noise") or on the positions from third differences ("kinematic_sensor_noise"),
    windows of 100."""
    if option == "kinematic_noise":
        return dict(noise_window=100)
    if option == "kinematic_sensor_noise" or option in _NOISE_LEARNING_DIRECT_OPTIONS:
        return dict(noise_window=100, noise_model="positions", noise_order=3)
    return {}


def make_controller(
    fit,
    data,
    *,
    option: str = "model_only",
    w_d: float = 1e-4,
    system="arm",
    rod_model=None,
    reference=None,
    model=None,
):
    """The controller of ``option`` on ``fit`` (a fitted estimator, its ``model_``, or a
    :class:`softkoop.LinearModel`) and its
    identification ``data`` = (Ys, Us) (the filter's noise covariances come from its one-step
    residuals).

    "model_only" / "local_data": :class:`softkoop.OffsetFreeMPC` with an output disturbance
    (``local_data`` differs only by its plant-knowledge data); "input_bias_model" /
    "local_data_input": an input disturbance; "online_rls": model_only whose model is adapted
    online by RLS every 25 samples (:class:`softkoop.adaptation.OnlineAdaptation`; ``fit`` must
    be an OnlineEDMD). ``system`` picks the weights and horizon: the arm (horizon 25, unit
    weights on every moving output, R_Δ = 0.3) or the grid (horizon 10, weights that measure
    the error in metres, :func:`softkoop.output_weights.metric_output_weights`). "kinematic":
    :func:`softkoop.model_only.model_only_controller` on the same task-agnostic data, a model
    over the kinematic coordinates of ``rod_model`` (``fit`` gives its delays and degree);
    "kinematic_metric": the same weighted by the position error at ``reference`` (p,);
    "kinematic_integral": kinematic_metric with the projected integrator (gain 0.01 per
    sample) of :class:`softkoop.kinematic_offset_free.KinematicOffsetFreeMPC`;
    "kinematic_guarded": that integrator with the guards of ``model_only_controller`` (held
    references only, gain scheduled by the target residual); "kinematic_learnt": the target
    input of the steady-state gain learnt online (:func:`learnt_gain_controller`);
    "kinematic_learnt_fast": the same with W_d = ``LEARNT_FAST_W_D``; "kinematic_noise" /
    "kinematic_sensor_noise": kinematic_guarded with the measurement noise learnt online per
    coordinate / on the positions (third differences); "pod_modes": :func:`pod_controller`, the
    grid's model-only controller; "kinematic_path": kinematic_guarded on local data of
    :func:`path_local_data` (``data`` then holds those windows; the task controller is
    :func:`path_controller`); "kinematic_path_prior": the same option on the path's
    prior-centred refits; "kinematic_path_qramp_direct" / "kinematic_path_qramp_direct_noise":
    the task run ramped straight from rest along q (the latter learning the sensor noise), and
    the other "kinematic_path_qramp_direct_*" variants that controller with the options of
    ``_DIRECT_PATH_EXTRAS`` (each entry says what it adds). ``model``: a fitted
    KinematicModel the kinematic options use instead of fitting one on ``data`` (``data`` then
    gives the filter's residuals)."""
    import warnings

    from softkoop.adaptation import OnlineAdaptation
    from softkoop.offset_free import OffsetFreeMPC
    from softkoop.output_weights import metric_output_weights

    if option not in CONTROLLERS:
        raise ValueError(f"option: expected one of {CONTROLLERS}, got {option!r}")
    if option in ("kinematic_learnt", "kinematic_learnt_fast"):
        fast = option == "kinematic_learnt_fast"
        return learnt_gain_controller(
            fit,
            data,
            rod_model=rod_model,
            reference=reference,
            w_d=LEARNT_FAST_W_D if fast else w_d,
        )
    if option == "pod_modes":
        return pod_controller(fit, data, w_d=w_d)
    if option in ("kinematic_bilinear", "kinematic_bilinear_current"):
        return bilinear_controller(
            fit,
            data,
            rod_model=rod_model,
            reference=reference,
            w_d=w_d,
            bilinear_terms="current" if option.endswith("_current") else "all",
        )
    if option == "kinematic_local_velocity":
        return local_velocity_controller(
            fit, data, rod_model=rod_model, reference=reference, w_d=w_d
        )
    if option.startswith("kinematic"):
        from softkoop.model_only import model_only_controller

        if rod_model is None:
            raise ValueError("rod_model: the kinematic options need the plant's rod model")
        metric = option != "kinematic"
        if metric and reference is None:
            raise ValueError(f"reference: the {option} option weighs at the reference")
        ctrl = model_only_controller(
            rod_model,
            *data,
            reference=reference if metric else None,
            W_d=w_d,
            integral_gain=0.01 if option != "kinematic" and option != "kinematic_metric" else None,
            **(
                {}
                if option
                in (
                    "kinematic_guarded",
                    "kinematic_noise",
                    "kinematic_sensor_noise",
                    *PATH_OPTIONS,
                )
                else dict(hold_samples=0, residual_scale=None)
            ),
            **_noise_settings(option),
            **_DIRECT_PATH_EXTRAS.get(option, {}),
            # the fit's settings, unless the model is given (fitted elsewhere)
            **(
                dict(
                    delays=fit.delays,
                    degree=fit.degree,
                    ridge=PATH_RIDGE if option in PATH_OPTIONS else 0.0,
                )
                if model is None
                else {}
            ),
            model=model,
        )
        if option in _TARGET_SUPPORT_MARGINS:
            from softkoop.target_support import data_input_box, restrict_target_inputs

            inner = ctrl.inner
            box = data_input_box(
                data[1],
                _TARGET_SUPPORT_MARGINS[option],
                inner.target.u_min,
                inner.target.u_max,
                include=np.zeros(inner.n_inputs),  # the ramp from rest starts at u = 0
            )
            restrict_target_inputs(inner, *box)
        return ctrl
    lm = getattr(fit, "model_", fit)  # a fitted estimator or its LinearModel
    moving = moving_outputs(data[0])  # the clamped points cannot move
    disturbance = "input" if option in ("input_bias_model", "local_data_input") else "output"
    if system == "grid":
        kw = dict(horizon=10, Q=metric_output_weights(lm, moving), R=1e-4, R_delta=None)
    else:
        kw = dict(horizon=25, Q=moving, R=1e-2, R_delta=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # input bias: n_d = m < p, reported by the filter
        ctrl = OffsetFreeMPC(
            lm,
            **kw,
            u_min=-1.0,
            u_max=1.0,
            disturbance=disturbance,
            estimator=dict(residuals=data, W_d=w_d),
        )
    if option == "online_rls":
        return OnlineAdaptation(ctrl, fit, every=25)
    return ctrl


# "kinematic_learnt": the SteadyGainLearner's options, and R on u − u_s (a heavier weight than
# the default 1e-2 keeps the applied input near the learnt target input)
LEARNT_GAIN_OPTIONS = dict(rate=0.05)
LEARNT_GAIN_R = 0.3
LEARNT_FAST_W_D = 1e-3  # the disturbance walk of "kinematic_learnt_fast" (scaled²)


def learnt_gain_controller(fit, data, *, rod_model, reference, w_d: float = 1e-4):
    """The "kinematic_learnt" option: :func:`softkoop.model_only.model_only_controller` with
    metric weights at ``reference`` and the target input of the steady-state gain learnt
    online (``LEARNT_GAIN_OPTIONS``, R = ``LEARNT_GAIN_R``) instead of the projected
    integrator."""
    from softkoop.model_only import model_only_controller

    if rod_model is None or reference is None:
        raise ValueError(
            "rod_model/reference: kinematic_learnt needs the rod model and the reference"
        )
    return model_only_controller(
        rod_model,
        *data,
        reference=reference,
        delays=fit.delays,
        degree=fit.degree,
        R=LEARNT_GAIN_R,
        W_d=w_d,
        steady_gain_learning=dict(LEARNT_GAIN_OPTIONS),
    )


# "kinematic_local_velocity": the LocalVelocityModel's options and the window (samples)
LOCAL_VELOCITY_OPTIONS = dict(prior_samples=20.0, forgetting=0.99, min_excitation=1e-3)
LOCAL_VELOCITY_EVERY = 25


def local_velocity_controller(fit, data, *, rod_model, reference, w_d: float = 1e-4):
    """The "kinematic_local_velocity" option: the ``kinematic_sensor_noise`` controller whose
    linear model over q is re-identified online in velocity form from its own samples
    (:class:`softkoop.local_adaptation.LocalModelAdaptation` around a
    :class:`softkoop.local_velocity_model.LocalVelocityModel` with ``LOCAL_VELOCITY_OPTIONS``,
    windows of ``LOCAL_VELOCITY_EVERY`` samples), its prior the global model and the
    information of the task-agnostic ``data`` = (Ys, Us)."""
    from softkoop.local_adaptation import LocalModelAdaptation
    from softkoop.local_velocity_model import LocalVelocityModel

    ctrl = make_controller(
        fit,
        data,
        option="kinematic_sensor_noise",
        w_d=w_d,
        rod_model=rod_model,
        reference=reference,
    )
    lin = ctrl.inner.model
    d = lin.n_delays
    Z = [lin.lift_trajectory(ctrl.chains.encode(y), u) for y, u in zip(*data)]
    U = [lin.u_scaler.transform(np.asarray(u)[d:]) for u in data[1]]
    local = LocalVelocityModel(lin, Z, U, **LOCAL_VELOCITY_OPTIONS)
    return LocalModelAdaptation(ctrl, local, every=LOCAL_VELOCITY_EVERY)


# "kinematic_bilinear": the ridge of the bilinear fit (pykoop's alpha): m (N − 1) bilinear
# regressors beside the N linear ones, some of them nearly collinear over open-loop data
BILINEAR_RIDGE = 1e-6


def bilinear_controller(
    fit, data, *, rod_model, reference, w_d: float = 1e-4, bilinear_terms: str = "all"
):
    """The "kinematic_bilinear" option: the ``kinematic_sensor_noise`` controller (metric
    weights at ``reference``, the guarded integrator, the noise learnt on the positions) on a
    bilinear model over q (:class:`~softkoop.kinematic_model.KinematicEDMD` with
    ``form="bilinear"``, the dictionary of ``fit``, ridge ``BILINEAR_RIDGE``, the inputs
    multiplying ``bilinear_terms`` of :class:`~softkoop.bilinear.BilinearEDMD`) of the
    task-agnostic ``data`` = (Ys, Us): the inner controller is
    :class:`softkoop.bilinear_offset_free.BilinearOffsetFreeMPC`."""
    from softkoop.model_only import model_only_controller

    if rod_model is None or reference is None:
        raise ValueError(
            "rod_model/reference: kinematic_bilinear needs the rod model and the reference"
        )
    return model_only_controller(
        rod_model,
        *data,
        reference=reference,
        delays=fit.delays,
        degree=fit.degree,
        ridge=BILINEAR_RIDGE,
        W_d=w_d,
        integral_gain=0.01,
        **_noise_settings("kinematic_sensor_noise"),
        form="bilinear",
        bilinear_terms=bilinear_terms,
    )


def pod_model(data, *, n_modes: int = 16, delays: int = 1):
    """The ``pod_modes`` controller's model of ``data`` = (Ys, Us):
    :func:`softkoop.pod_model.fit_pod_model` with ``n_modes`` modes and ``delays`` past
    samples (one delay carries the velocity the positions alone miss)."""
    from softkoop.pod_model import fit_pod_model

    return fit_pod_model(*data, n_modes=n_modes, delays=delays)


def pod_controller(fit, data, *, w_d: float = 1e-4):
    """The ``pod_modes`` controller: :class:`softkoop.OffsetFreeMPC` on a POD model of the
    task-agnostic ``data`` = (Ys, Us) (:func:`pod_model`) with the output disturbance on its
    modes (:func:`softkoop.pod_model.mode_output_disturbance`), W and V from the model's
    one-step residuals, disturbance random walk ``w_d``; horizon 10, unit weights on the moving
    outputs (the model's one output scale makes the cost the squared error in metres), R = 1e-4
    on u − u_s, |u| ≤ 1, the QP by the primal-dual active-set method (under noise many of the
    40 × 10 inputs reach or leave their bounds between samples). ``fit`` is used when it is
    already such a model (a LinearModel whose lift is a PODLift: one fit per seed), else the
    model is fitted on ``data``."""
    import warnings

    from softkoop.estimation import OffsetFreeWarning
    from softkoop.offset_free import OffsetFreeMPC
    from softkoop.output_weights import metric_output_weights
    from softkoop.pod_model import PODLift, mode_output_disturbance

    lm = fit if isinstance(getattr(fit, "lifter", None), PODLift) else pod_model(data)
    with warnings.catch_warnings():
        # n_d = r < p: offset-free in the modes' span only, which the module docstring states
        warnings.simplefilter("ignore", OffsetFreeWarning)
        return OffsetFreeMPC(
            lm,
            horizon=10,
            Q=metric_output_weights(lm),
            R=1e-4,
            R_delta=None,
            u_min=-1.0,
            u_max=1.0,
            disturbance=mode_output_disturbance(lm),
            estimator=dict(residuals=data, W_d=w_d),
            qp_method="primal_dual",
        )


def path_local_data(
    fit,
    rod_model,
    data,
    reference,
    seed: int,
    *,
    option="kinematic_path",
    progress=None,
    settings: dict | None = None,
):
    """Model-only local data of a task for the ``kinematic_path`` option: closed-loop
    identification rounds along the kinematic path from rest to ``reference`` (p,)
    (:func:`softkoop.path_identification.path_identification`, the controller of each step the
    ``kinematic_path`` controller of :func:`make_controller` on the current data, with the
    dictionary of ``fit``, starting from the task-agnostic ``data`` = (Ys, Us)).

    ``option`` "kinematic_path_qramp" ramps each run from rest along q; "kinematic_path_prior"
    centres each refit on the last accepted step's model
    (``prior_weight`` = ``PATH_PRIOR_WEIGHT``; the task controller then uses ``result.model``).
    ``settings``: further keyword arguments of ``path_identification`` (e.g. a smaller path
    for a test; default its own defaults).

    Returns ``((Ys, Us), result, via)``: the data of the last accepted step's model (local
    windows; the open-loop ``data`` when no step was accepted), the
    :class:`~softkoop.path_identification.PathIdentification`, and the shape (p,) the task's
    controller holds before it moves to the reference (:class:`softkoop.path_approach.PathApproach`:
    the path's last accepted shape short of the reference; None when none was accepted).
    """
    import warnings

    from softkoop.kinematics import KinematicChains
    from softkoop.path_identification import (
        kinematic_path_reference,
        path_identification,
        rest_outputs,
    )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped base: constant channels of the q fit
        chains = KinematicChains.from_rod_model(rod_model, data[0])

    if option not in PATH_OPTIONS:
        raise ValueError(f"option: expected one of {PATH_OPTIONS}, got {option!r}")

    def factory(Y, U, ref, model=None):
        return make_controller(
            fit, (Y, U), option=option, rod_model=rod_model, reference=ref, model=model
        )

    res = path_identification(
        rod_model,
        chains,
        reference,
        factory,
        data,
        seed=seed,
        prior_weight=PATH_PRIOR_WEIGHT if option == "kinematic_path_prior" else None,
        approach_ramp=_approach_ramp(option),
        progress=progress,
        **(settings or {}),
    )
    below = [s["alpha"] for s in res.steps if s["accepted"] and s["alpha"] < 1.0]
    via = (
        kinematic_path_reference(chains, rest_outputs(rod_model), reference, max(below))
        if below
        else None
    )
    if not res.Y:
        warnings.warn(
            "path_local_data: no step of the path identification was accepted; the controller "
            "falls back to the open-loop data",
            UserWarning,
            stacklevel=2,
        )
        return data, res, via
    return (res.Y, res.U), res, via


def path_controller(fit, data, *, rod_model, reference, via, option="kinematic_path", model=None):
    """The ``kinematic_path`` task controller: :func:`make_controller`'s ``option`` (one of
    ``PATH_OPTIONS``) controller on the path's local ``data`` (or on ``model``, the path's last
    accepted model, with ``data`` its residuals), approaching ``reference`` through ``via``
    (:class:`softkoop.path_approach.PathApproach`, as the path's runs did)."""
    from softkoop.path_approach import PathApproach
    from softkoop.path_identification import rest_outputs

    ctrl = make_controller(
        fit, data, option=option, rod_model=rod_model, reference=reference, model=model
    )
    return PathApproach(
        ctrl,
        ctrl.chains,
        rest_outputs(rod_model),
        reference,
        via=None if option in _DIRECT_PATH_OPTIONS else via,
        ramp=_approach_ramp(option),
    )


def _approach_ramp(option: str) -> str:
    """The ramp from rest of a path option's runs (:class:`softkoop.path_approach.PathApproach`)."""
    return "kinematic" if option in ("kinematic_path_qramp", *_DIRECT_PATH_OPTIONS) else "positions"


def adapt_figures(ctrl) -> dict:
    """Median RLS and rebuild times [ms] of an adapting controller ({} otherwise)."""
    t = getattr(ctrl, "adapt_timings", None)
    if not t or not t["rls"]:
        return {}
    local = getattr(ctrl, "local", None)
    return {
        **({} if local is None else {"local_accepted": int(local.n_accepted)}),
        "adapt_updates": len(t["rls"]),
        "rls_ms_median": float(np.median(t["rls"]) * 1e3),
        "rebuild_ms_median": float(np.median(t["rebuild"]) * 1e3) if t["rebuild"] else None,
    }
