"""Deep Koopman autoencoder with control (thesis ch. 3; docs/deep_koopman.md).

The encoder ψ lifts outputs y to a latent z, a linear Koopman layer advances it,
``z+ = K z + B u``, and the decoder ψ⁻¹ maps back to y. Training minimises thesis eq. 3.9,
``L = L1 + λ1 L2 + λ2 L3 + R`` (reconstruction, S-step prediction, metric loss, l2 weight
decay), with minibatch Adam. The network, the losses, their gradients, the optimiser and the
loop are C++ (``softkoop._core.deep``); no PyTorch at run time. This module adds argument
checks, scaling, validation, early stopping, progress bars, checkpoints and the export to a
:class:`~softkoop.linear_model.LinearModel`.

Coordinates: y and u are scaled channel-wise to [-1, 1] (:class:`AffineScaler` fitted on the
training data) and the network works in scaled coordinates; every public
method takes and returns physical units.

Delays: with ``n_delays = d > 0`` the encoder input is the stacked history
``x_k = [y_k, y_{k-1}, …, y_{k-d}]`` (p(d+1) values; the decoder reconstructs all of it and
y_k is its first block). Outputs that are positions only (the arm's tracking points) do not
determine the velocity, so a static ψ(y_k) cannot predict y_{k+1}; one delay supplies it, as
the delay state of EDMD does (docs/deep_koopman.md). ``d = 0`` is the thesis network.

Linear output maps for control (``to_linear_model(output_map=...)``), both fitted on the
training data at the end of ``fit``:

* ``"lstsq"``: the latent state does not contain y, so ``C`` is fitted by least squares from
  encoded training states to scaled outputs, ``C = argmin Σ_k ‖y_k − C ψ(x_k)‖²`` (``C_``);
  K and B are the trained ones. ``simulate(..., output="linear")`` is this model's rollout.
* ``"state"``: a state-inclusive lift ``z = [x_k; u_{k-1}, …, u_{k-d}; 1; ψ(x_k)]`` (the
  delay-d EDMD dictionary of degree 1, augmented with the learned features),
  so ``C = [I_p 0]`` is an exact selection, with ``A, B`` refitted by ridge least squares on the
  training snapshot pairs (EDMD with the encoder as dictionary). ``simulate(..., output="state")``
  is its rollout.

The decoder rollout (``output="decoder"``) stays the predictor for accuracy reports; the
report gives all three so the cost of going linear in y is visible.

State-inclusive network (``state_inclusive=True``): the network input is
EDMD's delay state ``ζ_k = [y_k, …, y_{k-d}, u_{k-1}, …, u_{k-d}]`` (scaled; Bruder ordering) and the lifted state carries it exactly, ``z = [ζ; φ(ζ)]`` with φ the encoder
MLP (the thesis encoder, its full width: z has p(d+1) + m d + N entries, e.g. 36 + 10 + 48 for
the arm with one delay; keeping φ at the thesis' 48 / 816 rather than shrinking it to fit the
thesis' total width keeps the thesis encoder unchanged, and with delays ζ alone would nearly
fill 48). The Koopman layer gets a bias, ``z+ = K z + B u + c`` (the constant of EDMD's degree-1
dictionary), and the decoder is the selection of y_k from z plus the decoder MLP r applied to
the φ block, ``ŷ = z[:p] + r(φ)``, r's last layer zero at initialisation (``decoder=None``: no
r). L1, L2, L3 and the weight decay are the thesis losses applied to this network, on the p
outputs. ``to_linear_model()`` is then exact: ``z = [ζ; 1; φ(ζ)]``, A = [K c] (+ the constant's
row), the trained B and ``C = [I_p 0]``; it equals the network's rollout without r.

Warm start (``warm_start="edmd"``, state-inclusive only): before training, the ζ block of
K, c and B is set to the least-squares fit ``ζ_{k+1} ≈ A ζ_k + c + B u_k`` over the training
pairs — the model of ``softkoop.EDMD(delays=d, degree=1)`` on the same data and scaling — and
the φ block is decoupled (K's φ rows and columns, c_φ and B_φ zero). The untrained network
then reproduces EDMD's rollouts exactly, and ``fit(..., monitor="rollout")`` keeps the epoch
(0 = the warm start) with the smallest validation rollout RMSE.

Stability: the thesis trains K unconstrained. With ``koopman_max_norm = r > 0`` every Adam step
is followed by the projection of K onto ``{‖K‖₂ <= r}`` (singular values clipped, done in C++,
spectral_projection.hpp), so ρ(K) <= ‖K‖₂ <= r and long latent rollouts stay bounded; the losses are the
thesis ones. ``lr_schedule="cosine"`` anneals the Adam step size from ``lr`` to ``lr_min`` over
the epochs of a ``fit`` call.

Staged training: :meth:`DeepKoopman.set_training_options` changes the loss and optimiser
settings (``n_steps``, λs, step size, …) of a trained or loaded model and keeps its weights and
Adam state; ``fit(..., keep_weights=True)`` continues from it. A second stage with ``n_steps``
covering whole trajectories makes the loss the long-horizon rollout error itself, at one window
per trajectory.

Data: trajectories of T+1 outputs with T inputs (``U[k]`` acts between ``Y[k]`` and
``Y[k+1]``) or with T+1 inputs, the last unused; the lengths decide, as for EDMD
(docs/trajectory_data.md).

Divergence: training raises :class:`TrainingDiverged` on a non-finite loss or gradient and
on a loss grown beyond ``divergence_factor`` times the fit's lowest (``DeepKoopman``); the
model keeps its state at the end of the last complete epoch.

Files: ``_model`` (the network, encode/decode, rollouts), ``_training`` (fit, monitors, stages,
checkpoints), ``_export`` (linear exports, warm start), ``_protocol_model`` (the model protocol), ``_widen`` (more latent features), ``_io`` (save/load),
``_network`` and ``_data`` (the C++ network factory, the trajectory layouts).
"""

from __future__ import annotations

from softkoop import _core
from softkoop.deep._export import EncoderLift
from softkoop.deep._model import DeepKoopman
from softkoop.deep._protocol_model import DeepKoopmanModel

__all__ = ["DeepKoopman", "DeepKoopmanModel", "EncoderLift", "TrainingDiverged"]

TrainingDiverged = _core.deep.TrainingDiverged

# Pickles (a LinearModel's lift) and the API docs name the public path, not the private module
# a class happens to live in: a file written now loads after the package's files move again.
for _cls in (DeepKoopman, DeepKoopmanModel, EncoderLift):
    _cls.__module__ = __name__
del _cls
