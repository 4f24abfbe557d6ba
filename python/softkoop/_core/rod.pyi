"""
Cosserat rod engine (PyElastica 1.0.0 semantics): systems of rods, forcings, boundary conditions, dampers, joints, sampled and batch simulation.
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['ImplicitStepper', 'RodSystem', 'element_split', 'element_split_active', 'element_split_min_elements', 'element_split_stats', 'set_element_split', 'simulate', 'simulate_batch']
class RodSystem:
    """
    A system of Cosserat rods stepped together with PositionVerlet.
    Add rods, then forcings/constraints/dampers/joints by rod index (FIFO order), then finalize().
    """
    def __copy__(self) -> RodSystem:
        ...
    def __deepcopy__(self, memo: typing.Any) -> RodSystem:
        ...
    def __init__(self) -> None:
        ...
    def add_actuated_uniform_force(self, rod: typing.SupportsInt | typing.SupportsIndex, direction: numpy.ndarray, scale: typing.SupportsFloat | typing.SupportsIndex) -> int:
        """
        UniformForces with total force scale*u*direction, u the next input; returns its input offset.
        """
    def add_damper(self, rod: typing.SupportsInt | typing.SupportsIndex, protocol: str, time_step: typing.SupportsFloat | typing.SupportsIndex, gamma: typing.SupportsFloat | typing.SupportsIndex, gamma2: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        """
        AnalyticalLinearDamper: protocol 'damping_constant' (gamma), 'uniform' (gamma) or 'physical'
        (gamma = translational, gamma2 = rotational).
        """
    def add_endpoint_forces(self, rod: typing.SupportsInt | typing.SupportsIndex, start_force: numpy.ndarray, end_force: numpy.ndarray, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_fixed_constraint(self, rod: typing.SupportsInt | typing.SupportsIndex, node_indices: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], element_indices: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]) -> None:
        ...
    def add_fixed_joint(self, first_rod: typing.SupportsInt | typing.SupportsIndex, first_connect_idx: typing.SupportsInt | typing.SupportsIndex, second_rod: typing.SupportsInt | typing.SupportsIndex, second_connect_idx: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex, kt: typing.SupportsFloat | typing.SupportsIndex, nut: typing.SupportsFloat | typing.SupportsIndex = 0.0, rest_rotation_matrix: typing.Any = None) -> int:
        ...
    def add_free_joint(self, first_rod: typing.SupportsInt | typing.SupportsIndex, first_connect_idx: typing.SupportsInt | typing.SupportsIndex, second_rod: typing.SupportsInt | typing.SupportsIndex, second_connect_idx: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_general_constraint(self, rod: typing.SupportsInt | typing.SupportsIndex, node_indices: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], element_indices: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], translational_constraint_selector: typing.Annotated[collections.abc.Sequence[bool], "FixedSize(3)"], rotational_constraint_selector: typing.Annotated[collections.abc.Sequence[bool], "FixedSize(3)"]) -> None:
        ...
    def add_gravity(self, rod: typing.SupportsInt | typing.SupportsIndex, acc_gravity: numpy.ndarray) -> int:
        ...
    def add_hinge_joint(self, first_rod: typing.SupportsInt | typing.SupportsIndex, first_connect_idx: typing.SupportsInt | typing.SupportsIndex, second_rod: typing.SupportsInt | typing.SupportsIndex, second_connect_idx: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex, kt: typing.SupportsFloat | typing.SupportsIndex, normal_direction: numpy.ndarray) -> int:
        ...
    def add_muscle_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, beta: numpy.ndarray, s: numpy.ndarray, period: typing.SupportsFloat | typing.SupportsIndex, wave_number: typing.SupportsFloat | typing.SupportsIndex, phase_shift: typing.SupportsFloat | typing.SupportsIndex, direction: numpy.ndarray, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex) -> int:
        """
        PyElastica MuscleTorques with the envelope beta(s_k) pre-evaluated at s = cumsum(rest_lengths)/L.
        """
    def add_one_end_fixed(self, rod: typing.SupportsInt | typing.SupportsIndex) -> None:
        """
        OneEndFixedBC: node 0 and element 0 clamped at their current values.
        """
    def add_rod(self, positions: numpy.ndarray, directors: numpy.ndarray, radius: typing.Any, density: typing.Any, *, youngs_modulus: typing.SupportsFloat | typing.SupportsIndex, shear_modulus: typing.SupportsFloat | typing.SupportsIndex, alpha_c: typing.SupportsFloat | typing.SupportsIndex = 0.9642857142857143, rest_sigma: typing.Any = None, rest_kappa: typing.Any = None, shear_matrix: typing.Any = None, bend_matrix: typing.Any = None, name: str = '') -> int:
        """
        Add a rod from explicit arrays: positions (n_nodes, 3), directors (n_elems, 3, 3) rows d1,d2,d3,
        radius/density scalar or (n_elems,), rest_sigma (n_elems, 3), rest_kappa (n_elems-1, 3),
        shear_matrix (n_elems, 3, 3), bend_matrix (n_elems-1, 3, 3) override the moduli.
        """
    def add_spline_muscle_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, n_control_points: typing.SupportsInt | typing.SupportsIndex, base_length: typing.SupportsFloat | typing.SupportsIndex, torque_scale: typing.SupportsFloat | typing.SupportsIndex, component: typing.SupportsInt | typing.SupportsIndex, max_rate: typing.SupportsFloat | typing.SupportsIndex = ..., profile: str = 'current') -> int:
        """
        Spline muscle torques (docs/theory/rod.md §8); returns the offset of its n_control_points inputs. profile: 'current' evaluates the spline at the current arclength whenever an input changes, 'material' at the rest arclength (a fixed linear map of the inputs).
        """
    def add_straight_rod(self, n_elements: typing.SupportsInt | typing.SupportsIndex, start: numpy.ndarray, direction: numpy.ndarray, normal: numpy.ndarray, base_length: typing.SupportsFloat | typing.SupportsIndex, base_radius: typing.Any, density: typing.Any, *, youngs_modulus: typing.SupportsFloat | typing.SupportsIndex, shear_modulus: typing.SupportsFloat | typing.SupportsIndex, alpha_c: typing.SupportsFloat | typing.SupportsIndex = 0.9642857142857143, rest_sigma: typing.Any = None, rest_kappa: typing.Any = None, name: str = '') -> int:
        """
        Add a straight rod (PyElastica straight_rod geometry). Returns the rod index.
        """
    def add_uniform_forces(self, rod: typing.SupportsInt | typing.SupportsIndex, force: typing.SupportsFloat | typing.SupportsIndex, direction: numpy.ndarray) -> int:
        """
        PyElastica UniformForces (total force).
        """
    def add_uniform_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, torque: typing.SupportsFloat | typing.SupportsIndex, direction: numpy.ndarray) -> int:
        """
        PyElastica UniformTorques (lab-frame total).
        """
    def assign(self, other: RodSystem) -> None:
        """
        Overwrite this system with a copy of `other` (views taken before become invalid).
        """
    def copy(self) -> RodSystem:
        """
        Deep copy (state, caches, everything).
        """
    def director(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_elems, 3, 3) view of directors (rows d1, d2, d3).
        """
    def external_forces(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_nodes, 3) external forces [N] (lab).
        """
    def external_torques(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_elems, 3) external torques [N m] (local).
        """
    def finalize(self) -> None:
        ...
    def n_elems(self, rod: typing.SupportsInt | typing.SupportsIndex) -> int:
        ...
    def omega(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_elems, 3) view of angular velocities [rad/s] (local).
        """
    def position(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_nodes, 3) view of node positions [m] (lab).
        """
    def relative_rotation(self, first_rod: typing.SupportsInt | typing.SupportsIndex, first_idx: typing.SupportsInt | typing.SupportsIndex, second_rod: typing.SupportsInt | typing.SupportsIndex, second_idx: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 3]"]:
        """
        C1·C2ᵀ of the current frames (PyElastica get_relative_rotation_two_systems).
        """
    def reset_actuators(self) -> None:
        ...
    def rod_data(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> dict:
        """
        Copies of a rod's model constants, strains and energies (diagnostics).
        """
    def set_inputs(self, u: numpy.ndarray) -> None:
        ...
    def set_legacy_damping(self, rod: typing.SupportsInt | typing.SupportsIndex, nu: typing.Any, nu_for_torques: typing.Any = None) -> None:
        """
        Legacy (PyElastica <= 0.2.4) per-length internal damping nu [kg/(m s)] (docs/theory/rod.md §4.2).
        """
    def stable_dt(self) -> float:
        """
        Stability estimate [s] including joint stiffness (docs/theory/rod.md §9).
        """
    def step(self, dt: typing.SupportsFloat | typing.SupportsIndex, n: typing.SupportsInt | typing.SupportsIndex = 1, stepper: str = 'PositionVerlet') -> float:
        """
        Advance n steps of size dt; returns the new time. Raises SimulationDiverged on NaN. With
        stepper='implicit', advance n·dt by implicit midpoint steps of at most dt.
        """
    def velocity(self, rod: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
        """
        Live (n_nodes, 3) view of node velocities [m/s] (lab).
        """
    @property
    def finalized(self) -> bool:
        ...
    @property
    def n_inputs(self) -> int:
        ...
    @property
    def n_rods(self) -> int:
        ...
    @property
    def step_count(self) -> int:
        ...
    @step_count.setter
    def step_count(self, arg1: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def time(self) -> float:
        ...
    @time.setter
    def time(self, arg1: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def total_elems(self) -> int:
        ...
    @property
    def total_nodes(self) -> int:
        ...
class ImplicitStepper:
    """
    The implicit stepper of a finalized system (its rods and joints): implicit midpoint or
    Rosenbrock-W, chosen by `integrator`. It is kept between simulate calls
    (simulate(..., stepper='implicit', implicit_stepper=it)) so that its factored Jacobian
    and adaptive step survive from one call to the next.
    """
    def __init__(self, system: RodSystem, integrator: str = 'midpoint', rosenbrock_refresh: typing.SupportsInt | typing.SupportsIndex = 10, corotated_jacobian: bool = True) -> None:
        """
        integrator: 'midpoint' (implicit midpoint rule, Newton) or 'rosenbrock' (the
        two-stage Rosenbrock-W method ROS2, steps of dt under an error control, lone rods
        without joints;
        rosenbrock_refresh: steps between refreshes of its matrix;
        corotated_jacobian: midpoint, lone rods: reuse the factored Jacobian rotated with
        the elements since it was built (docs/implicit.md), else as it was built).
        """
    @property
    def stats(self) -> dict:
        """
        Counters since construction: steps, rejected, newton_iterations, jacobians, residuals, min_dt, max_error (Rosenbrock-W: largest error estimate of an accepted step).
        """
def element_split() -> str:
    """
    The policy for splitting one rod's explicit step over two threads by element ranges: 'off' (the default), 'auto' (rods of at least element_split_min_elements() elements, when the machine has two hardware threads and timing says the split is faster) or 'on' (every rod of at least 32 elements). The initial value comes from the environment variable SOFTKOOP_ROD_SPLIT. Results are bit-identical either way; simulate_batch's worker threads never split.
    """
def element_split_active(n_elements: typing.SupportsInt | typing.SupportsIndex) -> bool:
    """
    True if a rod of n_elements elements stepped on this thread now would be split.
    """
def element_split_min_elements() -> int:
    """
    The rod size [elements] from which the 'auto' policy splits a rod's step.
    """
def element_split_stats() -> dict:
    """
    Counters since the process started: split kernel calls ('jobs'), their chunks (one element range of one phase each) and how many of those the worker thread ran ('worker_chunks'; the rest ran on the stepping thread while the worker was not running).
    """
def set_element_split(mode: str, min_elements: typing.SupportsInt | typing.SupportsIndex | None = None) -> None:
    """
    Set the split policy for the whole process (see element_split). mode: 'off', 'on' or 'auto'; min_elements (optional, >= 32): the rod size from which 'auto' splits. Not meant to be called while other threads step rods.
    """
def simulate(system: RodSystem, U: numpy.ndarray, steps_per_sample: typing.SupportsInt | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, tracking: numpy.ndarray, record_positions: bool = False, record_velocities: bool = False, record_directors: bool = False, stepper: str = 'PositionVerlet', progress: typing.Any = None, implicit_stepper: ImplicitStepper = None) -> dict:
    """
    Advance `system` in place through schedule U (T, n_inputs) (zero-order hold); returns a dict of
    arrays with T+1 samples: t, tracking (T+1, n_tracking, 3) and the requested records (with
    stepper='implicit' also implicit_stats: steps, rejected, newton_iterations, jacobians, residuals,
    min_dt). implicit_stepper: an ImplicitStepper on `system` to continue with (it keeps its
    Jacobian between calls; its counters accumulate).
    """
def simulate_batch(system: RodSystem, U: numpy.ndarray, steps_per_sample: typing.SupportsInt | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, tracking: numpy.ndarray, record_positions: bool = False, record_velocities: bool = False, record_directors: bool = False, stepper: str = 'PositionVerlet', threads: typing.SupportsInt | typing.SupportsIndex = 0, progress: typing.Any = None) -> dict:
    """
    Simulate B independent copies of `system` (unchanged) under U (B, T, n_inputs) on C++ threads with
    the GIL released; progress(done, B) is called from the main thread; Ctrl-C cancels.
    With stepper='implicit' also implicit_stats: one counter dict per trajectory.
    """
