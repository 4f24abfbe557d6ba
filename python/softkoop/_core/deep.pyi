"""
Deep Koopman autoencoder core (C++ training loop).
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Network32', 'Network64', 'TrainingDiverged', 'Windows32', 'Windows64', 'kernel_isa']
class TrainingDiverged(RuntimeError):
    """
    Training produced a non-finite loss or gradient; attributes epoch and batch. The model was restored to the end of the last complete epoch.
    """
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
    def __init__(self, n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, encoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], decoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], activation: str, lambda1: typing.SupportsFloat | typing.SupportsIndex, lambda2: typing.SupportsFloat | typing.SupportsIndex, weight_decay: typing.SupportsFloat | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex, state_inclusive: bool = False, n_decoded: typing.SupportsInt | typing.SupportsIndex = 0, bilinear: bool = False) -> None:
        """
        state_inclusive: z = [x; phi(x)], Koopman bias, decoder = first n_decoded rows of x plus the decoder MLP of phi (autoencoder.hpp). bilinear: z+ = K z + B u + sum_i u_i H_i z (block 'H' = [H_1 ... H_m], zero-initialised).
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
    def __init__(self, n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, encoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], decoder: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], activation: str, lambda1: typing.SupportsFloat | typing.SupportsIndex, lambda2: typing.SupportsFloat | typing.SupportsIndex, weight_decay: typing.SupportsFloat | typing.SupportsIndex, n_steps: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex, threads: typing.SupportsInt | typing.SupportsIndex, state_inclusive: bool = False, n_decoded: typing.SupportsInt | typing.SupportsIndex = 0, bilinear: bool = False) -> None:
        """
        state_inclusive: z = [x; phi(x)], Koopman bias, decoder = first n_decoded rows of x plus the decoder MLP of phi (autoencoder.hpp). bilinear: z+ = K z + B u + sum_i u_i H_i z (block 'H' = [H_1 ... H_m], zero-initialised).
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
