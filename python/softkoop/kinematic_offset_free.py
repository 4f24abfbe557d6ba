"""Offset-free MPC in kinematic coordinates: the filter, target and MPC act on q = κ(y).

The tracking-point positions of a rod robot are a trigonometric function of its bending, and
the bending responds nearly linearly to the muscle torques (docs/identification.md, "Kinematic
observables"). A linear model over the kinematic coordinates q of
:class:`~softkoop.kinematics.KinematicChains` therefore holds the robot's steady states much
better than a linear model over y, and q determines y exactly (forward kinematics). This
controller encodes the measured outputs and the reference, ``q = κ(y)``, ``q_ref = κ(r)``, and
runs :class:`~softkoop.offset_free.OffsetFreeMPC` on the inner linear model over q
(:attr:`softkoop.kinematic_model.KinematicModel.inner`). Reaching q_ref without offset reaches
r without offset, since κ is one-to-one on the chains.

The weights on q decide what "closest" means whenever q_ref is not met exactly (the target's
least squares, the transient): unit weights count a radian at the base like a radian at the tip.
``Q="metric"`` weights them by the position error they make at the reference instead,
``Q = S Jᵀ D_y⁻² J S`` with J = ∂y/∂q at κ(reference) (forward kinematics), S the q scaler's
and D_y the y scaler's half ranges: the linearised cost of the scaled position error, as a
y-space controller would weigh it.

With more coordinates than inputs the target calculator can only meet q_ref in the least-squares
sense on the model's steady states, which leaves an offset wherever the model's steady-state gain
is wrong, even for references the plant holds. ``integral_gain`` adds the outer loop of
:class:`softkoop.closed_loop.IntegralAction` in q: the reference given to the MPC is
``q_ref + c``, ``c_{k+1} = c_k + gain · P (q_ref − q_k)``, with P the projector onto the range
of the model's steady-state gain (:func:`softkoop.closed_loop.steady_gain_projection`). At a
steady state P (q_ref − q) = 0, and near a reference the plant holds, where the model's gain
approximates the plant's, that leaves q = q_ref.

Two guards keep the integrator from winding up where the model cannot follow it. Conditional
integration (``anti_windup``): an input whose steady-state target lies on its bound cannot move
any further, so the error is projected onto the range of the gain of the *other* inputs only
(no integration when every target input is on a bound). ``anti_windup="directional"``
freezes only the inputs the integrator would push further into their bound: an input whose
target is on its bound stays free when the step's least-squares input change through the
model's gain, ``G⁺ P (q_ref − q)``, points back inside (the clamping condition of conditional
integration, applied per input); the bounds the reference itself needs keep serving the
integrator, the ones a disturbance saturates stop winding it up. Once an input is held on its
bound, the reference is in general out of reach and the integrator's fixed point,
``P (q_ref − q) = 0``, decides which residual is left: with the orthogonal projector it is the
least-squares one in radians, not the one the target calculator (and the task) weighs.
``projection="target"`` projects in the target's weights W instead (physical q),
``P_W = G_f (G_fᵀ W G_f)⁺ G_fᵀ W`` over the free inputs' gain columns G_f, whose fixed point
``G_fᵀ W (q_ref − q) = 0`` is the stationarity condition of the bounded least squares
``min ‖q_ref − q‖_W`` with the saturated inputs held (to the model's gain error); the
directional test then uses the same weighted least-squares input change. The target's
weights are the position error scaled by the y scaler's half range per channel
(``Q="metric"``), which weighs an axis with a small range (along a nearly straight arm) far
above the others; ``projection="positions"`` takes ``W = Jᵀ J`` at ``metric_reference``
instead, the unscaled position error in metres, so the fixed point is the bounded least
squares of the positions themselves (docs/estimation.md, "The integrator's metric under held
inputs"). ``projection_gain`` replaces the model's gain in the projection (an estimate of the
plant's, :mod:`softkoop.free_gain`). A gain scheduled by the target
residual (``residual_scale``): the integrator's gain is ``gain / (1 + ρ / residual_scale)``
with ρ the last target's largest |q_s − (q_ref + c)|, so it integrates at full speed near an
admissible steady state and slows where the target calculator is already far from the
corrected reference. Integrating only a held reference (``hold_samples``): while the reference
moves (a ramp) the error is a transient the MPC itself removes, and integrating it winds up.

The identification residuals give the filter's measurement covariance V on q, far below the
noise of real sensors. ``noise_window`` learns that noise online instead
(:class:`softkoop.noise_estimation.DifferenceNoiseEstimator` on the encoded q, model-free):
when the window first fills and every ``noise_window`` samples after, the diagonal of V is
raised to the estimated variance where that is larger (never below the residuals' V) when a
variance changed by more than a factor 2 — the filter then averages the noise rather than
passing it to the MPC. The filter's gain follows by its Riccati recursion, one covariance step
per sample
(:meth:`softkoop.estimation.KalmanFilter.set_measurement_noise`), so no DARE is solved on the
control path. ``noise_model="positions"`` estimates the noise where the sensor makes it, σ_y
of each position channel, and maps it through the encoding: V = V_residuals + J_κ Σ_y J_κᵀ
(J_κ = ∂κ/∂y at the measured shape), a full covariance, since κ turns the independent noise
of neighbouring points into correlated noise of the segment angles.

A ramped reference leaves the filter's split between the lifted state and the output
disturbance far from the held shape's: while the arm moves, the model's transient error goes into
d̂ and into the model's slowest modes, and with the output disturbance on every coordinate the
filter sheds that split no faster than those modes (as W_d grows its slowest error mode tends to
the model's own slowest mode). The target follows the stale d̂ and the integrator integrates the
error it causes, then unwinds it: a slow loop oscillation. ``restart_on_hold`` restarts the
filter on the first sample the reference is held, from the lift of the last measured outputs
and inputs with d̂ = 0 (:meth:`softkoop.estimation.KalmanFilter.reset_from_history`, as at the
start of a run): the lift of measured history is the state the model's own dynamics give, so
what d̂ learns afterwards is the held shape's offset, not the ramp's transient.

The measured error ``q_ref − q`` also carries every transient the loop removes by itself: the
arm's response to a disturbance step, which d̂ follows within a fraction of a second. The
integrator integrates that transient too and needs about 1/gain samples to unwind it, so after
a step the shape comes back at the integrator's pace, not the filter's.
``integrator_error="target"`` integrates the last target's predicted error instead,
``c ← c + gain · P (q_ref − q_s)`` with ``q_s = C z_s + d̂`` the steady output of the target
calculator for ``q_ref + c``: a function of d̂ and c only, with no plant transient in it. At a
steady state of the loop the filter's output equals the measurement, ``q = C ẑ + d̂ = q_s``, so
the fixed point ``P (q_ref − q) = 0`` is the same; the integrator then only moves the target
where its least squares (its metric, its bounds) leaves ``q_ref`` unmet, and d̂ carries the
model's error, including the gain error, as the output disturbance of offset-free MPC does.

``steady_gain_learning`` replaces the integrator by a target input that does not come from the
model's steady-state map at all (:class:`softkoop.steady_gain_learning.SteadyGainLearner`): once
the reference is held, a Newton integrator on the measured error in q, through a steady-state
gain learnt online from the loop's own settled points (secant updates from the model's gain),
moves the target input, and the MPC steers the model to its steady state at that input
(:meth:`softkoop.target.TargetCalculator.at_input`). While the reference moves, the model's own
target is used.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["KinematicOffsetFreeMPC"]


class KinematicOffsetFreeMPC:
    """Model-only offset-free MPC on a kinematic model: ``control(y_measured, reference) -> u``.

    Parameters
    ----------
    model : softkoop.kinematic_model.KinematicModel
        With a linear inner model (``KinematicEDMD(form="linear")``: the inner controller is
        :class:`~softkoop.offset_free.OffsetFreeMPC`) or a bilinear one
        (``form="bilinear"``: :class:`~softkoop.bilinear_offset_free.BilinearOffsetFreeMPC`,
        the filter, target and RTI MPC on the model linearised where each is used; the
        integrator's projection then uses the steady-state gain of the linear part, at u = 0
        scaled).
    residuals : (Y, U), optional
        Physical identification data (positions, inputs); encoded to q for the filter's noise
        covariances (:func:`softkoop.estimation.noise_from_residuals`).
    Q : float, (n_q,) or (n_q, n_q) array, or "metric"
        Weights of the kinematic coordinates (scaled), default 1; "metric": the position-error
        weights at ``metric_reference`` (module docstring).
    metric_reference : (p,) array, optional
        The positions [m] where the metric weights are evaluated (the task's reference);
        needed with ``Q="metric"``.
    metric_points, metric_regularisation, metric_units :
        Per-point weights, the regularisation and the units ("scaled" or "metres") of the
        metric weights (:meth:`metric_weights`).
    estimator : dict, optional
        Further keyword arguments of :class:`~softkoop.estimation.KalmanFilter` (W_d, ...).
    integral_gain : float, optional
        Gain per sample (0 < gain ≤ 1) of the projected integrator on q (module docstring);
        default none.
    max_correction : float
        Bound on each coordinate's correction (rad or m).
    anti_windup : bool or "directional"
        Conditional integration: integrate only in the range of the gain of the inputs whose
        target is inside its bounds (True), or of those and the inputs on a bound the step would
        move back inside ("directional"; module docstring). Default off.
    projection : {"orthogonal", "target", "positions"}
        The metric of the integrator's projection (module docstring): orthogonal in physical q,
        weighted by the target calculator's weights (the bounded least squares' fixed point
        once inputs are held on their bounds), or by the position error itself at
        ``metric_reference``, ``W = Jᵀ J`` in metres (the task's least squares; needs
        ``metric_reference``). Default "orthogonal".
    projection_gain : (n_q, m) array, optional
        The steady-state gain ∂q/∂u (physical q per physical u) the integrator's projection and
        its directional test use instead of the inner model's (module docstring), e.g. an
        estimate from closed-loop data (:mod:`softkoop.free_gain`); needs ``integral_gain``.
        Default the inner model's :func:`~softkoop.closed_loop.steady_gain`.
    residual_scale : float, optional
        Target residual (q units, rad or m) at which the integrator's gain is halved (module
        docstring); default none (a constant gain).
    hold_samples : int
        The integrator runs once the reference has been unchanged for this many samples (0:
        always; module docstring).
    noise_window : int, optional
        Learn the measurement noise online over windows of this many samples (module
        docstring); default off (V from the residuals).
    steady_gain_learning : dict or True, optional
        The learnt target input (module docstring): True or keyword arguments of
        :class:`~softkoop.steady_gain_learning.SteadyGainLearner` (rate, regularisation,
        settle_samples, ...); it starts once the reference has been held ``hold_samples``
        samples. Exclusive with ``integral_gain``. Default off.
    noise_model : {"coordinates", "positions"}
        What the online noise estimate measures (module docstring): "coordinates", the
        variance of each encoded coordinate (V's diagonal raised to it); "positions", the
        white noise σ_y of each position channel, the sensor's own, mapped through the
        encoding (:meth:`encoded_noise_covariance`, full) and added to the residuals' V.
    noise_order : int
        Order of the finite differences the noise is estimated from
        (:class:`~softkoop.noise_estimation.DifferenceNoiseEstimator`): 2, or 3 to keep more
        of the motion out of σ̂ (a moving reference).
    integrator_error : {"measured", "target"}
        The error the integrator integrates (module docstring): the measured one,
        ``q_ref − q``, or the last target's predicted one, ``q_ref − q_s`` (q_s = C z_s + d̂,
        the steady state the loop is heading for under the current d̂). Default "measured".
    restart_on_hold : bool
        Restart the filter from the lift of the measured history, d̂ = 0, on the first sample
        the reference is held (module docstring). Default off. ``restarts`` counts them.
    **mpc
        Keyword arguments of :class:`~softkoop.offset_free.OffsetFreeMPC` (horizon, R,
        R_delta, u_min, u_max, du_max, disturbance, ...).

    Attributes
    ----------
    inner : OffsetFreeMPC on the q model; ``timings``, ``qp_failures``, ``last_target`` are
    its own (``timings["encode"]`` adds the encoding time per call [s]; ``timings["total"]``
    is the whole call). ``learner``: the SteadyGainLearner, or None.
    """

    def __init__(
        self,
        model,
        *,
        residuals=None,
        Q=1.0,
        metric_reference=None,
        metric_points=None,
        metric_regularisation: float = 0.0,
        metric_units: str = "scaled",
        estimator=None,
        integral_gain: float | None = None,
        max_correction: float = 0.5,
        anti_windup: bool = False,
        projection: str = "orthogonal",
        projection_gain=None,
        residual_scale: float | None = None,
        hold_samples: int = 0,
        noise_window: int | None = None,
        steady_gain_learning=None,
        noise_model: str = "coordinates",
        noise_order: int = 2,
        restart_on_hold: bool = False,
        integrator_error: str = "measured",
        **mpc,
    ):
        from softkoop._validation import positive_float
        from softkoop.bilinear import BilinearModel
        from softkoop.closed_loop import steady_gain
        from softkoop.kinematic_model import KinematicModel
        from softkoop.linear_model import LinearModel
        from softkoop.offset_free import OffsetFreeMPC

        if not isinstance(model, KinematicModel) or not isinstance(
            model.inner, (LinearModel, BilinearModel)
        ):
            raise TypeError(
                "model: expected a KinematicModel with a linear or bilinear inner model "
                f"(KinematicEDMD(form='linear' or 'bilinear')), got {type(model).__name__}"
            )
        self.bilinear = isinstance(model.inner, BilinearModel)
        self.model, self.chains = model, model.chains
        est = dict(estimator or {})
        if residuals is not None:
            try:
                Y, U = residuals
            except (TypeError, ValueError) as exc:
                raise TypeError("residuals: expected a pair (Y, U) of trajectory lists") from exc
            Ys = [Y] if isinstance(Y, np.ndarray) and Y.ndim == 2 else list(Y)
            est["residuals"] = ([self.chains.encode(y) for y in Ys], U)
        if metric_units not in ("scaled", "metres"):
            raise ValueError(f"metric_units: expected 'scaled' or 'metres', got {metric_units!r}")
        if metric_units != "scaled" and not (isinstance(Q, str) and Q == "metric"):
            raise ValueError(
                f"metric_units={metric_units!r} sets the units of the metric weights; it needs "
                "Q='metric' (explicit Q weights have their own units)"
            )
        if isinstance(Q, str):
            if Q != "metric":
                raise ValueError(f"Q: expected weights or 'metric', got {Q!r}")
            if metric_reference is None:
                raise ValueError("metric_reference: Q='metric' needs the positions to weigh at")
            Q = self.metric_weights(
                model, metric_reference, metric_points, metric_regularisation, metric_units
            )
        if self.bilinear:
            from softkoop.bilinear_offset_free import BilinearOffsetFreeMPC

            if steady_gain_learning is not None and steady_gain_learning is not False:
                raise ValueError(
                    "steady_gain_learning: needs a linear inner model (its target input sets "
                    "the linear target calculator's); use KinematicEDMD(form='linear')"
                )
            self.inner = BilinearOffsetFreeMPC(model.inner, Q=Q, estimator=est, **mpc)
        else:
            self.inner = OffsetFreeMPC(model.inner, Q=Q, estimator=est, **mpc)
        self.n_inputs, self.n_outputs = self.inner.n_inputs, self.chains.n_outputs
        self._encode_s: list = []
        self._ref = None  # (reference, its encoding): held references are encoded once
        self.last_outputs = None  # the encoded q of the last call (the inner model's outputs)
        self.integral_gain = None
        if projection not in ("orthogonal", "target", "positions"):
            raise ValueError(
                f"projection: expected 'orthogonal', 'target' or 'positions', got {projection!r}"
            )
        if projection == "positions" and metric_reference is None:
            raise ValueError(
                "metric_reference: projection='positions' weighs at the reference's positions; "
                "pass them"
            )
        self._W = None
        self._G_pinv = None  # the gain's least-squares inverse, formed on first use
        if integral_gain is not None:
            self.integral_gain = positive_float(integral_gain, "integral_gain")
            if self.integral_gain > 1.0:
                raise ValueError(f"integral_gain: must be in (0, 1], got {integral_gain}")
            if projection == "target":  # the target's weights on scaled q, in physical q
                h = model.q_scaler.half_range
                self._W = self.inner.target.Q / np.outer(h, h)
            elif projection == "positions":  # the position error [m²] per physical q
                r = as_array(metric_reference, "metric_reference", shape=(self.n_outputs,))
                _, J = self.chains.decode(self.chains.encode(r), jacobian=True)
                self._W = J.T @ J
            self.set_projection_gain(
                steady_gain(model.inner) if projection_gain is None else projection_gain
            )
        elif projection_gain is not None:
            self.set_projection_gain(projection_gain)  # raises: the projection is off
        self.max_correction = positive_float(max_correction, "max_correction")
        if anti_windup not in (False, True, "directional"):
            raise ValueError(
                f"anti_windup: expected False, True or 'directional', got {anti_windup!r}"
            )
        self.anti_windup = anti_windup
        if integrator_error not in ("measured", "target"):
            raise ValueError(
                f"integrator_error: expected 'measured' or 'target', got {integrator_error!r}"
            )
        self.integrator_error = integrator_error
        if int(hold_samples) != hold_samples or hold_samples < 0:
            raise ValueError(f"hold_samples: expected an integer >= 0, got {hold_samples!r}")
        self.hold_samples, self._held = int(hold_samples), 0
        self.residual_scale = (
            None if residual_scale is None else positive_float(residual_scale, "residual_scale")
        )
        self.correction = np.zeros(self.chains.n_coordinates)
        self.noise = None
        self.noise_updates = 0  # how often the filter's V was changed for the noise
        if noise_model not in ("coordinates", "positions"):
            raise ValueError(
                f"noise_model: expected 'coordinates' or 'positions', got {noise_model!r}"
            )
        self.noise_model = noise_model
        noise_order = positive_int(noise_order, "noise_order", minimum=2)
        if noise_window is None and (noise_model != "coordinates" or noise_order != 2):
            raise ValueError(
                "noise_model/noise_order: they set the online noise estimate, which is off "
                f"(noise_model={noise_model!r}, noise_order={noise_order}); pass noise_window "
                "to turn it on, or leave them at their defaults"
            )
        if noise_window is not None:
            from softkoop.noise_estimation import DifferenceNoiseEstimator

            n = self.chains.n_coordinates if noise_model == "coordinates" else self.n_outputs
            self.noise = DifferenceNoiseEstimator(n, noise_window, order=noise_order)
            # The gain after a change of V needs to be close, not exact: a loose stop of the
            # Riccati recursion ends it far sooner (each step is an O(n³) covariance update on
            # the control path).
            self.inner.estimator.riccati_rtol = 1e-4
            self._V0 = self.inner.estimator.V.copy()
            self._V_floor = np.diag(self._V0).copy()
            self._samples = 0
        self.learner = None
        if steady_gain_learning is not None and steady_gain_learning is not False:
            self.learner = self._make_learner(steady_gain_learning)
        if restart_on_hold not in (False, True):
            raise ValueError(f"restart_on_hold: expected True or False, got {restart_on_hold!r}")
        self.restart_on_hold = restart_on_hold
        self.restarts = 0  # how often the estimate was restarted from the lifted history
        self._history: list = []  # (q_j, u_{j-1}) of the last samples, for the restart

    def _make_learner(self, options):
        """The SteadyGainLearner on the inner model's scales, weights and input bounds."""
        from softkoop.closed_loop import steady_gain
        from softkoop.steady_gain_learning import SteadyGainLearner

        if self.integral_gain is not None:
            raise ValueError(
                "steady_gain_learning: exclusive with integral_gain (both set the offset "
                "correction); pass one of them"
            )
        if options is True:
            options = {}
        if not isinstance(options, dict):
            raise TypeError(
                f"steady_gain_learning: expected True or a dict of options, got {options!r}"
            )
        lm, inner = self.model.inner, self.inner
        return SteadyGainLearner(
            steady_gain(lm),
            lm.y_scaler.half_range,
            lm.u_scaler.half_range,
            weights=inner.target.Q,
            u_min=-np.inf if inner.u_min is None else inner.u_min,
            u_max=np.inf if inner.u_max is None else inner.u_max,
            **options,
        )

    def _learnt_target(self, q, q_ref) -> None:
        """Set the inner target's input from the learner (module docstring)."""
        target = self.inner.target
        if self._held < self.hold_samples:
            target.input_override = None
            return
        if self._held == self.hold_samples or self.learner.u_target is None:
            last = self.inner.last_target
            self.learner.start(self.inner.u_prev if last is None else last.u)
        target.input_override = self.learner.step(q, q_ref, self.inner.u_prev)

    def _noise_step(self, y, q) -> None:
        """Feed the measurement to the noise estimate; every window, change the filter's V
        when a variance moved by more than 2× (the filter's gain follows by its Riccati
        recursion, off the control path)."""
        self.noise.update(q if self.noise_model == "coordinates" else y)
        self._samples += 1
        n, w = self.noise.count, self.noise.window
        if n < w or (n > w and self._samples % w):  # when the window fills, then every w
            return
        sigma = self.noise.sigma
        kf = self.inner.estimator
        if self.noise_model == "coordinates":
            V = kf.V.copy()
            V[np.diag_indices_from(V)] = np.maximum(
                self._V_floor, (sigma / self.model.q_scaler.half_range) ** 2
            )
        else:
            V = self._V0 + self.encoded_noise_covariance(q, sigma)
        old, new = np.diag(kf.V), np.diag(V)
        if np.any((new > 2.0 * old) | (new < 0.5 * old)):
            kf.set_measurement_noise(V)
            self.noise_updates += 1

    def encoded_noise_covariance(self, q, sigma_y) -> np.ndarray:
        """(n_q, n_q) covariance of the encoded noise, scaled q: ``S⁻¹ J_κ Σ_y J_κᵀ S⁻¹`` with
        Σ_y = diag(σ_y²) the white position noise (``sigma_y`` (p,) [m]), J_κ = ∂κ/∂y at the
        coordinates ``q`` (n_q,) (the pseudo-inverse of the forward kinematics' jacobian: the
        clamped base's rows are zero) and S the q scaler's half ranges. κ couples neighbouring
        points, so the encoded noise is correlated between coordinates: full, not diagonal."""
        s = as_array(sigma_y, "sigma_y", shape=(self.n_outputs,))
        _, J = self.chains.decode(
            as_array(q, "q", shape=(self.chains.n_coordinates,)), jacobian=True
        )
        Jk = np.linalg.pinv(J) / self.model.q_scaler.half_range[:, None]
        V = (Jk * s[None, :] ** 2) @ Jk.T
        return 0.5 * (V + V.T)

    @staticmethod
    def metric_weights(
        model, reference, point_weights=None, regularisation: float = 0.0, units: str = "scaled"
    ) -> np.ndarray:
        """(n_q, n_q) weights on scaled q: the scaled position error's Gauss-Newton matrix at
        ``reference`` (p,) [m], ``S Jᵀ D_y⁻¹ W_p D_y⁻¹ J S + λ I``.

        ``point_weights`` (n_points,): the weight of each tracking point's error (default 1;
        e.g. only the tip for a set-point task), ``regularisation`` λ ≥ 0: unit weight on the
        scaled coordinates, which keeps the coordinates no point weight sees near the
        reference's. ``units="metres"`` weighs the position error in metres instead,
        ``c · S Jᵀ W_p J S + λ I`` with c the ratio of the two matrices' traces (the overall
        size against R unchanged): every point and axis counts alike, as the task's RMSE
        does, where the y scaler's half ranges would weigh a point near the clamped base (or
        a barely moving axis) far above the tip. It decides the compromise whenever the
        reference is out of reach.
        """
        if units not in ("scaled", "metres"):
            raise ValueError(f"units: expected 'scaled' or 'metres', got {units!r}")
        chains = model.chains
        q_ref = chains.encode(as_array(reference, "metric_reference", shape=(chains.n_outputs,)))
        _, J = chains.decode(q_ref, jacobian=True)
        JS = J * model.q_scaler.half_range[None, :]
        if point_weights is not None:
            w = as_array(point_weights, "point_weights", shape=(chains.n_points,))
            if np.any(w < 0):
                raise ValueError("point_weights: expected weights >= 0")
            JS = np.sqrt(np.repeat(w, 3))[:, None] * JS
        lam = float(regularisation)
        if not lam >= 0:
            raise ValueError(f"regularisation: expected a number >= 0, got {regularisation!r}")
        JSs = JS / model.y_scaler.half_range[:, None]
        W = JSs.T @ JSs
        if units == "metres":
            Wm = JS.T @ JS
            if not np.trace(Wm) > 0:  # 0/0 below: no weighted point moves with q
                raise ValueError(
                    "point_weights: the metres weights need a moving tracking point with a "
                    "weight > 0; give one a positive weight"
                )
            W = Wm * (np.trace(W) / np.trace(Wm))
        W = W + lam * np.eye(JS.shape[1])
        return 0.5 * (W + W.T)

    def set_projection_gain(self, gain) -> None:
        """Use ``gain`` (n_q, m), ∂q/∂u in physical q per physical u, in the integrator's
        projection and its directional test from the next sample on (e.g. an estimate of the
        plant's gain, :func:`softkoop.free_gain.regress_steady_gain`); the correction is kept."""
        if self.integral_gain is None:
            raise ValueError(
                "projection_gain: the integrator's projection uses it, which is off; pass "
                "integral_gain too, or leave projection_gain unset"
            )
        self.gain = as_array(
            gain, "projection_gain", shape=(self.chains.n_coordinates, self.n_inputs)
        ).copy()
        self._projections: dict = {}
        self._G_pinv = None
        self.projection = self._projection(np.ones(self.n_inputs, dtype=bool))

    def _projection(self, free) -> np.ndarray:
        """Projector onto the steady-gain range of the inputs ``free`` (m,) bool; cached per
        pattern (the saturation pattern changes rarely)."""
        from softkoop.closed_loop import gain_range_projection

        key = free.tobytes()
        if key not in self._projections:
            if self._W is None:
                self._projections[key] = gain_range_projection(self.gain[:, free])
            else:
                G = self.gain[:, free]
                self._projections[key] = G @ self._weighted_pinv(G)
        return self._projections[key]

    def _weighted_pinv(self, G) -> np.ndarray:
        """(k, n_q) weighted least-squares inverse ``(Gᵀ W G)⁺ Gᵀ W`` of a gain G (n_q, k)
        in the target's weights (eigenvalues below 1e-10 of the largest dropped: the metric
        weights leave some directions nearly unweighted, and those still count)."""
        GtW = G.T @ self._W
        return np.linalg.pinv(GtW @ G, rcond=1e-10, hermitian=True) @ GtW

    def _gain_pinv(self) -> np.ndarray:
        """(m, n_q) least-squares inverse of the model's steady-state gain, in the
        projection's metric (computed once)."""
        if self._G_pinv is None:
            self._G_pinv = (
                np.linalg.pinv(self.gain) if self._W is None else self._weighted_pinv(self.gain)
            )
        return self._G_pinv

    def _integrator_step(self, q, q_ref) -> None:
        """One update of the correction c (module docstring: conditional, scheduled)."""
        gain, P = self.integral_gain, self.projection
        last = self.inner.last_target
        if self.integrator_error == "target":
            if last is None:
                return  # no target yet: nothing predicted to correct
            q = last.y  # the loop's predicted steady state under d̂ (module docstring)
        if last is not None:
            if self.anti_windup:
                m = self.n_inputs
                # the target's box: the MPC's bounds, or a tighter one (softkoop.target_support)
                box = self.inner if self.inner.target is None else self.inner.target
                lo = np.full(m, -np.inf) if box.u_min is None else box.u_min
                hi = np.full(m, np.inf) if box.u_max is None else box.u_max
                tol = 1e-6 * np.where(np.isfinite(hi - lo), np.abs(hi - lo), 1.0)
                low, high = last.u <= lo + tol, last.u >= hi - tol
                free = ~(low | high)
                if self.anti_windup == "directional" and not free.all():
                    du = self._gain_pinv() @ (P @ (q_ref - q))  # the step's input change
                    free |= (low & (du > 0)) | (high & (du < 0))
                P = self._projection(free)
            if self.residual_scale is not None:
                gain = gain / (1.0 + last.residual_m / self.residual_scale)
        self.correction = np.clip(
            self.correction + gain * (P @ (q_ref - q)), -self.max_correction, self.max_correction
        )

    def _restart_step(self, q) -> None:
        """Keep the history the lift needs; on the first held sample, restart the filter from
        the lift of the measured history with d̂ = 0 (module docstring)."""
        d = int(getattr(self.model.inner, "n_delays", 0))
        h = self._history
        if self._held == 1 and len(h) > d:
            ys = np.array([qj for qj, _ in h[len(h) - d - 1 :]])
            us = np.array([uj for _, uj in h[len(h) - d :]]).reshape(d, self.n_inputs)
            self.inner.estimator.reset_from_history(ys, us)
            self.restarts += 1
        h.append((q.copy(), self.inner.u_prev))
        del h[: max(0, len(h) - d - 1)]

    def set_model(self, linear_model, *, filter_gain: str = "dare") -> float:
        """Replace the inner linear model over q between samples (online adaptation, e.g.
        :class:`softkoop.local_adaptation.LocalModelAdaptation`); returns the rebuild time [s].

        The filter, the condensed MPC and the target calculator follow the new model
        (:meth:`softkoop.offset_free.OffsetFreeMPC.set_model`, the estimate kept;
        ``filter_gain``: the filter's new gain by the DARE or by the Riccati recursion); the
        integrator's projection and the learner keep their steady-state gain (the global
        model's, or the one :meth:`set_projection_gain` set), and the encoding is unchanged."""
        if self.bilinear:
            raise TypeError(
                "set_model: replaces a linear inner model; this controller's is bilinear "
                "(KinematicEDMD(form='bilinear'))"
            )
        rtol = self.inner.estimator.riccati_rtol
        dt = self.inner.set_model(linear_model, filter_gain=filter_gain)
        self.inner.estimator.riccati_rtol = rtol
        return dt

    @property
    def timings(self) -> dict:
        return {**self.inner.timings, "encode": self._encode_s}

    @property
    def qp_failures(self) -> int:
        """Failed QPs: the inner MPC's plus the learnt target's Newton steps."""
        learner = 0 if self.learner is None else self.learner.qp_failures
        return self.inner.qp_failures + learner

    @property
    def last_target(self):
        return self.inner.last_target

    def reset(self) -> None:
        """Forget the estimate, the input history, the warm start and the counters."""
        self.inner.reset()
        self._encode_s = []
        self.correction = np.zeros(self.chains.n_coordinates)
        self._ref, self._held = None, 0
        self._history, self.restarts = [], 0
        if self.noise is not None:
            self.noise.reset()
            self._samples = 0
            if self.noise_updates:
                # a restart is not on the control path: the residuals' gain at once
                self.inner.estimator.set_measurement_noise(self._V0, resolve="dare")
        if self.learner is not None:
            self.learner.reset()
            self.inner.target.input_override = None

    def control(self, y_measured, reference) -> np.ndarray:
        """Physical input u_k (m,) from the measured positions y_k (p,) and the reference (p,)
        [m]."""
        import time

        t0 = time.perf_counter()
        p = self.n_outputs
        y = as_array(y_measured, "y_measured", shape=(p,))
        q = self.chains.encode(y)
        r = as_array(reference, "reference", shape=(p,))
        if self._ref is None or not np.array_equal(r, self._ref[0]):
            self._ref = (r.copy(), self.chains.encode(r))
            self._held = 0
        else:
            self._held += 1
        q_ref = self._ref[1]
        self.last_outputs = q
        if self.noise is not None:
            self._noise_step(y, q)
        self._encode_s.append(time.perf_counter() - t0)
        if self.integral_gain is not None and self._held >= self.hold_samples:
            self._integrator_step(q, q_ref)
            q_ref = q_ref + self.correction
        if self.learner is not None:
            self._learnt_target(q, q_ref)
        if self.restart_on_hold:
            self._restart_step(q)
        u = self.inner.control(q, q_ref)
        # the whole call: the encoding, the integrator and the inner controller
        self.inner.timings["total"][-1] = time.perf_counter() - t0
        return u
