"""The model-only controller of a rod robot, in one call: a kinematic-coordinate model of
task-agnostic open-loop data and offset-free MPC on it.

The model is :class:`~softkoop.kinematic_model.KinematicEDMD` (EDMD over the kinematic
coordinates q = κ(y), exact forward-kinematics read-out), the controller
:class:`~softkoop.kinematic_offset_free.KinematicOffsetFreeMPC` (Kalman filter with an output
disturbance on q, steady-state target, dense MPC). It uses only the given data, the measured
outputs, its references and its own inputs (docs/estimation.md).
"""

from __future__ import annotations

import warnings

__all__ = ["model_only_controller"]


def model_only_controller(
    rod_model,
    Y,
    U,
    *,
    reference=None,
    delays: int | None = None,
    degree: int | None = None,
    horizon: int = 25,
    R: float = 1e-2,
    R_delta: float = 0.3,
    input_bound: float = 1.0,
    W_d: float = 1e-4,
    integral_gain: float | None = None,
    hold_samples: int = 1,
    residual_scale: float | None = 0.1,
    noise_window: int | None = None,
    steady_gain_learning=None,
    noise_model: str = "coordinates",
    noise_order: int = 2,
    ridge: float | None = None,
    model=None,
    form: str = "linear",
    bilinear_terms: str = "all",
    step_detection=None,
    anti_windup=False,
    projection: str = "orthogonal",
    restart_on_hold: bool = False,
    integrator_error: str = "measured",
    metric_units: str = "scaled",
    projection_gain=None,
):
    """Identify and build the model-only controller of ``rod_model``.

    Parameters
    ----------
    rod_model : softkoop.rod.RodModel or KinematicChains
        Gives the tracking-point chains (fixed bases detected from ``Y``).
    Y, U : lists of (T_i + 1, p) outputs [m] and (T_i + 1, m) or (T_i, m) inputs
        Task-agnostic data (e.g. open-loop runs from rest under random inputs, or the data of
        :func:`softkoop.closed_loop_identification.closed_loop_identification`).
    reference : (p,) array, optional
        The task's reference [m]: the coordinates are weighted by the position error they make
        there (``Q="metric"`` of :class:`KinematicOffsetFreeMPC`); default unit weights.
    metric_units : {"scaled", "metres"}
        That position error scaled per channel by the data's half ranges, or in metres
        (:meth:`KinematicOffsetFreeMPC.metric_weights`).
    delays, degree : the EDMD dictionary over q (default 2 and 1).
    horizon, R, R_delta : MPC settings (samples; weights on scaled u − u_s and Δu).
    input_bound : float
        Inputs are bounded to [−bound, bound].
    W_d : float
        Random-walk variance of the output-disturbance states (scaled²).
    integral_gain : float, optional
        The projected integrator on q of :class:`KinematicOffsetFreeMPC` (default off).
    hold_samples, residual_scale :
        The integrator's guards (:class:`KinematicOffsetFreeMPC`): it runs once the reference
        has been held ``hold_samples`` samples, its gain halved at a target residual of
        ``residual_scale`` (rad or m; None: a constant gain).
    noise_window : int, optional
        Learn the measurement noise online over windows of this many samples
        (:class:`KinematicOffsetFreeMPC`); default off.
    steady_gain_learning : dict or True, optional
        The target input from the steady-state gain learnt online
        (:class:`~softkoop.steady_gain_learning.SteadyGainLearner` options); exclusive with
        ``integral_gain``. Default off.
    noise_model : {"coordinates", "positions"}
        What that estimate measures: each encoded coordinate's variance, or the white noise
        of each position channel mapped through the encoding (full covariance;
        :class:`KinematicOffsetFreeMPC`).
    noise_order : int
        Order of the finite differences of that estimate (2 or 3).

    ridge : float
        Ridge (Tikhonov) weight of the EDMD regression (``alpha`` of :class:`softkoop.EDMD`):
        a local model fitted on a few short windows needs it; default 0.
    model : softkoop.kinematic_model.KinematicModel, optional
        A model fitted elsewhere (e.g. :func:`softkoop.prior_centred_fit.prior_centred_refit`)
        to use instead of fitting one on ``Y, U``; ``Y, U`` then give the filter's residuals
        only. ``delays``, ``degree`` and ``ridge`` are the fit's: giving any of them together
        with ``model`` raises a ValueError.
    form : {"linear", "bilinear"}
        The model over q (:class:`~softkoop.kinematic_model.KinematicEDMD`): linear (the
        controller's inner MPC :class:`~softkoop.offset_free.OffsetFreeMPC`), or bilinear,
        ``z⁺ = A z + B u + Σ_j u_j H_j z`` (the inner controller
        :class:`~softkoop.bilinear_offset_free.BilinearOffsetFreeMPC`: time-varying filter,
        linearised target, real-time-iteration MPC). Ignored with ``model``.
    bilinear_terms : {"all", "current"}
        The features the inputs multiply in the bilinear fit
        (:class:`~softkoop.bilinear.BilinearEDMD`); only with ``form="bilinear"``.
    anti_windup : bool or "directional"
        The integrator's conditional integration (:class:`KinematicOffsetFreeMPC`); default
        off.
    projection : {"orthogonal", "target", "positions"}
        The metric of the integrator's projection (:class:`KinematicOffsetFreeMPC`).
    projection_gain : (n_q, m) array, optional
        The gain of the integrator's projection (:class:`KinematicOffsetFreeMPC`); default the
        model's.
    step_detection : bool or dict, optional
        Reset the output disturbance's covariance when the filter's innovations show a step
        (``step_detection`` of :class:`softkoop.estimation.KalmanFilter`); default off.
    restart_on_hold : bool
        Restart the filter from the lift of the measured history (d̂ = 0) on the first sample
        the reference is held (:class:`KinematicOffsetFreeMPC`); default off.
    integrator_error : {"measured", "target"}
        What the integrator integrates: the measured error, or the last target's predicted
        one (:class:`KinematicOffsetFreeMPC`); default "measured".

    Returns
    -------
    KinematicOffsetFreeMPC (its ``model`` is the fitted KinematicModel).
    """
    from softkoop._validation import positive_float
    from softkoop.kinematic_model import KinematicEDMD, KinematicModel
    from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC

    bound = positive_float(input_bound, "input_bound")
    if model is not None:
        if not isinstance(model, KinematicModel):
            raise TypeError(
                "model: expected a softkoop.kinematic_model.KinematicModel, "
                f"got {type(model).__name__}"
            )
        given = [
            k for k, v in dict(delays=delays, degree=degree, ridge=ridge).items() if v is not None
        ]
        if given:
            raise ValueError(
                f"{', '.join(given)}: settings of the fit, which a given model skips; "
                "leave them unset with model, or drop model to fit one"
            )
    if metric_units != "scaled" and reference is None:
        raise ValueError(
            f"metric_units={metric_units!r}: the metric weights are taken at the reference; "
            "pass reference, or leave metric_units='scaled'"
        )
    delays = 2 if delays is None else delays
    degree = 1 if degree is None else degree
    ridge = 0.0 if ridge is None else ridge
    with warnings.catch_warnings():
        # a clamped base is a constant channel of the q data; its coefficients are zeroed
        warnings.simplefilter("ignore")
        if model is None:
            extra = {} if form == "linear" else dict(bilinear_terms=bilinear_terms)
            model = KinematicEDMD(
                rod_model, form=form, delays=delays, degree=degree, alpha=ridge, **extra
            ).fit(Y, U)
            model = model.model_
        return KinematicOffsetFreeMPC(
            model,
            residuals=(Y, U),
            Q=1.0 if reference is None else "metric",
            metric_reference=reference,
            metric_units=metric_units,
            horizon=horizon,
            R=R,
            R_delta=R_delta,
            u_min=-bound,
            u_max=bound,
            estimator=dict(W_d=W_d, step_detection=step_detection),
            integral_gain=integral_gain,
            anti_windup=anti_windup,
            projection=projection,
            projection_gain=projection_gain,
            hold_samples=hold_samples,
            residual_scale=residual_scale,
            noise_window=noise_window,
            steady_gain_learning=steady_gain_learning,
            noise_model=noise_model,
            noise_order=noise_order,
            restart_on_hold=restart_on_hold,
            integrator_error=integrator_error,
        )
