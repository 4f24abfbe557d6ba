"""
Deep Koopman autoencoder core (C++ training loop).
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['ForwardKinematics', 'KinematicDecoder', 'Network32', 'Network64', 'TrainingDiverged', 'Windows32', 'Windows64', 'kernel_isa']
class TrainingDiverged(RuntimeError):
    """
    Training produced a non-finite loss or gradient; attributes epoch and batch. The model was restored to the end of the last complete epoch.
    """
class ForwardKinematics:
    """
    Exact forward kinematics of tracking-point chains (forward_kinematics.hpp), the map of softkoop.kinematics.KinematicChains.decode, and its vector-Jacobian product.
    """
    def __init__(self, n_points: typing.SupportsInt | typing.SupportsIndex, chains: collections.abc.Sequence[collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]], base_frames: numpy.ndarray, fixed_bases: collections.abc.Sequence[numpy.ndarray | None]) -> None:
        ...
    def backward(self, Q: numpy.ndarray, G: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        J(Q)^T G per row: (n, n_coordinates).
        """
    def forward(self, Q: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        Positions Y (n, 3 n_points) of coordinates Q (n, n_coordinates).
        """
    @property
    def n_coordinates(self) -> int:
        ...
    @property
    def n_outputs(self) -> int:
        ...
class KinematicDecoder:
    """
    Decoder head: scaled bending state (+ residual) -> scaled outputs by exact forward kinematics (kinematic_decoder.hpp).
    """
    def __init__(self, kinematics: ForwardKinematics, n_blocks: typing.SupportsInt | typing.SupportsIndex, residual: bool, y_centre: numpy.ndarray, y_half_range: numpy.ndarray, q_centre: numpy.ndarray, q_half_range: numpy.ndarray) -> None:
        ...
    @property
    def input_rows(self) -> int:
        ...
    @property
    def output_rows(self) -> int:
        ...
class Windows64:
    """
    Training windows (y_k..y_{k+S}, u_k..u_{k+S-1}) inside trajectories.
    """
    def __init__(self, Y: numpy.ndarray, U: numpy.ndarray, lengths: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex) -> None:
        """
        Y (sum(T_i+1), p) and U (sum(T_i), m): trajectories stacked along axis 0.
        """
    def __len__(self) -> int:
        ...
    @property
    def n_steps(self) -> int:
        ...
class Network64:
    """
    Deep Koopman autoencoder with control; parameters in one flat vector.
    """
    def __init__(self, n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, encoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], decoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], activation: str, lambda1: typing.SupportsFloat | typing.SupportsIndex, lambda2: typing.SupportsFloat | typing.SupportsIndex, weight_decay: typing.SupportsFloat | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex, state_inclusive: bool = False, n_decoded: typing.SupportsInt | typing.SupportsIndex = 0, bilinear: bool = False, kinematic: KinematicDecoder = None) -> None:
        """
        state_inclusive: z = [x; phi(x)], Koopman bias, decoder = first n_decoded rows of x plus the decoder MLP of phi (autoencoder.hpp). bilinear: z+ = K z + B u + sum_i u_i H_i z (block 'H' = [H_1 ... H_m], zero-initialised). kinematic: a KinematicDecoder head after the decoder MLP (thesis network only).
        """
    def decode(self, Z: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi^-1(Z): (n, N) -> (n, p).
        """
    def encode(self, Y: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi(Y): (n, p) -> (n, N).
        """
    def evaluate(self, data: Windows64, chunk: typing.SupportsInt | typing.SupportsIndex = 4096) -> dict:
        ...
    def fit(self, data: Windows64, epochs: typing.SupportsInt | typing.SupportsIndex, batch_size: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, lr: typing.SupportsFloat | typing.SupportsIndex, beta1: typing.SupportsFloat | typing.SupportsIndex, beta2: typing.SupportsFloat | typing.SupportsIndex, eps: typing.SupportsFloat | typing.SupportsIndex, on_epoch: typing.Any = None, on_batch: typing.Any = None, koopman_max_norm: typing.SupportsFloat | typing.SupportsIndex = 0.0, gradient_mask: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex] | None = None, divergence_factor: typing.SupportsFloat | typing.SupportsIndex = 0.0, divergence_reference: typing.SupportsFloat | typing.SupportsIndex = ...) -> list:
        """
        Minibatch Adam until `epochs` epochs are done in total (GIL released). divergence_factor > 0: raise TrainingDiverged when a minibatch loss exceeds it times max(lowest loss of this call or divergence_reference, 1).
        """
    def get_adam(self) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], int]:
        ...
    def get_parameters(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    def loss_and_grad(self, data: Windows64, ids: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] | None = None, with_grad: bool = True) -> tuple[dict, typing.Any]:
        """
        Loss parts of the windows `ids` (default all) as one minibatch and dL/dtheta.
        """
    def rollout_latent(self, z0: numpy.ndarray, U: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        Latent rollout: z0 (n_traj, N), U (n_traj, T, m) -> (n_traj, T+1, N).
        """
    def set_adam(self, m: numpy.ndarray, v: numpy.ndarray, step: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def set_parameters(self, theta: numpy.ndarray) -> None:
        ...
    @property
    def bilinear(self) -> bool:
        ...
    @property
    def epochs_done(self) -> int:
        ...
    @epochs_done.setter
    def epochs_done(self, arg1: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def latent(self) -> int:
        ...
    @property
    def layout(self) -> list:
        """
        List of (name, rows, cols, offset, decayed); blocks are column-major in the vector.
        """
    @property
    def n_decoded(self) -> int:
        ...
    @property
    def n_parameters(self) -> int:
        ...
    @property
    def state_inclusive(self) -> bool:
        ...
    @property
    def threads(self) -> int:
        ...
class Windows32:
    """
    Training windows (y_k..y_{k+S}, u_k..u_{k+S-1}) inside trajectories.
    """
    def __init__(self, Y: numpy.ndarray, U: numpy.ndarray, lengths: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex) -> None:
        """
        Y (sum(T_i+1), p) and U (sum(T_i), m): trajectories stacked along axis 0.
        """
    def __len__(self) -> int:
        ...
    @property
    def n_steps(self) -> int:
        ...
class Network32:
    """
    Deep Koopman autoencoder with control; parameters in one flat vector.
    """
    def __init__(self, n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, encoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], decoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], activation: str, lambda1: typing.SupportsFloat | typing.SupportsIndex, lambda2: typing.SupportsFloat | typing.SupportsIndex, weight_decay: typing.SupportsFloat | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex, state_inclusive: bool = False, n_decoded: typing.SupportsInt | typing.SupportsIndex = 0, bilinear: bool = False, kinematic: KinematicDecoder = None) -> None:
        """
        state_inclusive: z = [x; phi(x)], Koopman bias, decoder = first n_decoded rows of x plus the decoder MLP of phi (autoencoder.hpp). bilinear: z+ = K z + B u + sum_i u_i H_i z (block 'H' = [H_1 ... H_m], zero-initialised). kinematic: a KinematicDecoder head after the decoder MLP (thesis network only).
        """
    def decode(self, Z: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi^-1(Z): (n, N) -> (n, p).
        """
    def encode(self, Y: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi(Y): (n, p) -> (n, N).
        """
    def evaluate(self, data: Windows32, chunk: typing.SupportsInt | typing.SupportsIndex = 4096) -> dict:
        ...
    def fit(self, data: Windows32, epochs: typing.SupportsInt | typing.SupportsIndex, batch_size: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, lr: typing.SupportsFloat | typing.SupportsIndex, beta1: typing.SupportsFloat | typing.SupportsIndex, beta2: typing.SupportsFloat | typing.SupportsIndex, eps: typing.SupportsFloat | typing.SupportsIndex, on_epoch: typing.Any = None, on_batch: typing.Any = None, koopman_max_norm: typing.SupportsFloat | typing.SupportsIndex = 0.0, gradient_mask: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex] | None = None, divergence_factor: typing.SupportsFloat | typing.SupportsIndex = 0.0, divergence_reference: typing.SupportsFloat | typing.SupportsIndex = ...) -> list:
        """
        Minibatch Adam until `epochs` epochs are done in total (GIL released). divergence_factor > 0: raise TrainingDiverged when a minibatch loss exceeds it times max(lowest loss of this call or divergence_reference, 1).
        """
    def get_adam(self) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], int]:
        ...
    def get_parameters(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    def loss_and_grad(self, data: Windows32, ids: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] | None = None, with_grad: bool = True) -> tuple[dict, typing.Any]:
        """
        Loss parts of the windows `ids` (default all) as one minibatch and dL/dtheta.
        """
    def rollout_latent(self, z0: numpy.ndarray, U: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        Latent rollout: z0 (n_traj, N), U (n_traj, T, m) -> (n_traj, T+1, N).
        """
    def set_adam(self, m: numpy.ndarray, v: numpy.ndarray, step: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def set_parameters(self, theta: numpy.ndarray) -> None:
        ...
    @property
    def bilinear(self) -> bool:
        ...
    @property
    def epochs_done(self) -> int:
        ...
    @epochs_done.setter
    def epochs_done(self, arg1: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def latent(self) -> int:
        ...
    @property
    def layout(self) -> list:
        """
        List of (name, rows, cols, offset, decayed); blocks are column-major in the vector.
        """
    @property
    def n_decoded(self) -> int:
        ...
    @property
    def n_parameters(self) -> int:
        ...
    @property
    def state_inclusive(self) -> bool:
        ...
    @property
    def threads(self) -> int:
        ...
def kernel_isa(dtype: str = 'float64') -> str:
    """
    Instruction set of the dense kernels in use ('baseline', 'avx2' or 'avx512').
    """
