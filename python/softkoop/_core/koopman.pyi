"""
EDMD with control and delays, online RLS, rollouts.
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['BilinearRollout', 'Dictionary', 'KinematicChains', 'LinearRollout', 'OnlineEdmd', 'fit_edmd', 'gram']
class Dictionary:
    """
    psi(zeta) = [zeta; monomials deg 2..P; RBFs; 1] on the Bruder delay state zeta = [y_k..y_{k-d}, u_{k-1}..u_{k-d}] (scaled coordinates).
    """
    def __init__(self, n_outputs: typing.SupportsInt | typing.SupportsIndex, n_inputs: typing.SupportsInt | typing.SupportsIndex, delays: typing.SupportsInt | typing.SupportsIndex, degree: typing.SupportsInt | typing.SupportsIndex = 1, rbf: str = 'none', rbf_centres: typing.Any = None, rbf_shape: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
    def delay_state(self, y_hist: numpy.ndarray, u_hist: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        zeta from y_hist (d+1, p) and u_hist (d, m), both oldest first.
        """
    def lift(self, zeta: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi of each row of zeta (K, n_zeta) -> (K, N).
        """
    def lift_trajectory(self, Y: numpy.ndarray, U: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        psi(zeta_k) for k = d .. T-1 of one trajectory -> (T-d, N).
        """
    def monomial_exponents(self, j: typing.SupportsInt | typing.SupportsIndex) -> list[int]:
        ...
    @property
    def degree(self) -> int:
        ...
    @property
    def delays(self) -> int:
        ...
    @property
    def n_features(self) -> int:
        ...
    @property
    def n_inputs(self) -> int:
        ...
    @property
    def n_monomials(self) -> int:
        ...
    @property
    def n_outputs(self) -> int:
        ...
    @property
    def n_rbf(self) -> int:
        ...
    @property
    def n_zeta(self) -> int:
        ...
    @property
    def rbf(self) -> str:
        ...
    @property
    def rbf_centres(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def rbf_shape(self) -> float:
        ...
class LinearRollout:
    """
    z+ = A z + B u, y = C z rollouts.
    """
    @staticmethod
    def kernel_isa() -> str:
        """
        Kernel of the learned rows' product on this CPU: 'avx512', 'avx2' or 'baseline'.
        """
    def __init__(self, A: numpy.ndarray, B: numpy.ndarray, C: numpy.ndarray) -> None:
        ...
    def final_state(self, z0: numpy.ndarray, U: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def simulate(self, z0: numpy.ndarray, U: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        z0 (N,), U (T, m) -> Y (T+1, p).
        """
    def simulate_batch(self, Z0: numpy.ndarray, U: numpy.ndarray, threads: typing.SupportsInt | typing.SupportsIndex = 1) -> numpy.typing.NDArray[numpy.float64]:
        """
        Z0 (B, N), U (B, T, m) -> Y (B, T+1, p).
        """
    def simulate_ready(self, z0: typing.Any, U: typing.Any) -> typing.Any:
        """
        simulate(z0, U) if both are C-contiguous float64 arrays, else None (no conversion).
        """
    def step_ready(self, z: typing.Any, u: typing.Any) -> typing.Any:
        """
        A z + B u for C-contiguous float64 z (N,), u (m,); None for other argument types.
        """
    @property
    def n_copy_rows(self) -> int:
        ...
    @property
    def output_is_selection(self) -> bool:
        ...
class BilinearRollout:
    """
    z+ = A z + B u + sum_j u_j H_j z, y = C z rollouts (bilinear Koopman).
    """
    def __init__(self, A: numpy.ndarray, B: numpy.ndarray, H: numpy.ndarray, C: numpy.ndarray) -> None:
        """
        A (N, N), B (N, m), H (m N, N) = [H_1; ...; H_m] stacked by rows, C (p, N).
        """
    def simulate_batch(self, Z0: numpy.ndarray, U: numpy.ndarray, threads: typing.SupportsInt | typing.SupportsIndex = 1) -> numpy.typing.NDArray[numpy.float64]:
        """
        Z0 (B, N), U (B, T, m) -> Y (B, T+1, p); SimulationDiverged on a non-finite state.
        """
    def step(self, z: numpy.ndarray, u: numpy.ndarray) -> numpy.typing.NDArray[numpy.float64]:
        """
        z (N,), u (m,) -> z_next (N,).
        """
class OnlineEdmd:
    """
    Recursive least squares EDMD (forgetting / window).
    """
    def __init__(self, dictionary: Dictionary, structured: bool = True, alpha: typing.SupportsFloat | typing.SupportsIndex = 0.0, forgetting: typing.SupportsFloat | typing.SupportsIndex = 1.0, window: typing.SupportsInt | typing.SupportsIndex = 0) -> None:
        ...
    def fit(self, Y: list, U: list) -> None:
        ...
    def partial_fit(self, Y: list, U: list) -> None:
        ...
    def reset_prior(self) -> None:
        ...
    @property
    def A(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def B(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def inverse_gram(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def learned_rows(self) -> list[int]:
        ...
    @property
    def n_updates(self) -> int:
        ...
    @property
    def theta(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
class KinematicChains:
    """
    Encoding of tracking-point positions into kinematic coordinates (chains of segments: rotation vector and length per segment).
    """
    def __init__(self, n_points: typing.SupportsInt | typing.SupportsIndex, chains: collections.abc.Sequence[collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]], base_frames: numpy.ndarray, free_bases: collections.abc.Sequence[bool]) -> None:
        """
        n_points tracking points; chains: point indices of each chain, base first; base_frames (n_chains, 3, 3): each base's frame (columns d1, d2, d3); free_bases: whether each base position is a coordinate.
        """
    def decode(self, Q: numpy.ndarray, base_positions: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Positions Y (S, 3 n_points) [m] of coordinates Q (S, n_coordinates) by forward kinematics; base_positions (n_chains, 3): the fixed bases' positions (rows of free bases are not read).
        """
    def encode(self, Y: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Kinematic coordinates (S, n_coordinates) of positions Y (S, 3 n_points) [m].
        """
    @property
    def n_coordinates(self) -> int:
        ...
    @property
    def n_outputs(self) -> int:
        ...
    @property
    def n_points(self) -> int:
        ...
def fit_edmd(dictionary: Dictionary, Y: list, U: list, alpha: typing.SupportsFloat | typing.SupportsIndex = 0.0, structured: bool = True, solver: str = 'cholesky', C: str = 'select', fallback_to_qr: bool = True, rcond_min: typing.SupportsFloat | typing.SupportsIndex = 1e-12) -> dict:
    """
    Batch EDMD fit on lists of C-contiguous (T_i, p) / (T_i, m) float64 trajectories (scaled). Returns a dict with A, B, C, learned_rows, n_pairs, rank, rcond, solver_used, warnings.
    """
def gram(dictionary: Dictionary, Y: list, U: list, structured: bool = True) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]]:
    """
    Gram matrices (G = sum v v^T, H = sum w v^T) of the regression (for tests and tools).
    """
