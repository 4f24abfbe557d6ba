"""
Engine of softkoop.elastica (PyElastica 1.0.0 scripts on the C++ rod system).
"""
from __future__ import annotations
import collections.abc
import numpy
import typing
__all__: list[str] = ['Engine']
class Engine:
    """
    A RodSystem assembled from a PyElastica-style description. Use the softkoop.elastica front end rather than this class directly.
    """
    def __init__(self) -> None:
        ...
    def add_analytical_damper(self, rod: typing.SupportsInt | typing.SupportsIndex, protocol: str, constant: typing.SupportsFloat | typing.SupportsIndex, rotational_constant: typing.SupportsFloat | typing.SupportsIndex, time_step: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        AnalyticalLinearDamper; protocol 'damping_constant' | 'uniform' | 'physical'.
        """
    def add_cylinder_plane_contact(self, body: typing.SupportsInt | typing.SupportsIndex, origin: numpy.ndarray, normal: numpy.ndarray, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        CylinderPlaneContact of a free cylinder with a plane: origin (3,) [m], unit normal (3,), k [N/m], nu [N·s/m].
        """
    def add_endpoint_forces(self, rod: typing.SupportsInt | typing.SupportsIndex, start_force: numpy.ndarray, end_force: numpy.ndarray, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        EndpointForces (lab, [N]), ramped over ramp_up_time [s].
        """
    def add_endpoint_forces_sinusoidal(self, rod: typing.SupportsInt | typing.SupportsIndex, start_force_mag: typing.SupportsFloat | typing.SupportsIndex, end_force_mag: typing.SupportsFloat | typing.SupportsIndex, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex, normal_direction: numpy.ndarray, roll_direction: numpy.ndarray) -> None:
        """
        EndpointForcesSinusoidal: magnitudes [N], ramp_up_time [s], normal and roll directions (3,) (roll = normal x tangent).
        """
    def add_general_constraint(self, rod: typing.SupportsInt | typing.SupportsIndex, nodes: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], elements: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], translational_selector: typing.Annotated[collections.abc.Sequence[bool], "FixedSize(3)"], rotational_selector: typing.Annotated[collections.abc.Sequence[bool], "FixedSize(3)"], restore_directors: bool) -> None:
        """
        GeneralConstraint (restore_directors=False) or FixedConstraint (all True).
        """
    def add_gravity(self, rod: typing.SupportsInt | typing.SupportsIndex, acc_gravity: numpy.ndarray) -> None:
        """
        GravityForces: F_i += m_i g (lab, [m/s²]).
        """
    def add_helical_buckling_bc(self, rod: typing.SupportsInt | typing.SupportsIndex, twisting_time: typing.SupportsFloat | typing.SupportsIndex, final_start_position: numpy.ndarray, final_end_position: numpy.ndarray, final_start_directors: numpy.ndarray, final_end_directors: numpy.ndarray, shrink_vel: numpy.ndarray, ang_vel: numpy.ndarray) -> None:
        """
        HelicalBucklingBC from the end data PyElastica derives ((3,) vectors, (3, 3) directors).
        """
    def add_hook_forcing(self, rod: typing.SupportsInt | typing.SupportsIndex, fn: typing.Any, name: str) -> None:
        """
        Python forcing `fn(time)` called at every dynamic stage (slow path).
        """
    def add_joint(self, kind: str, rod1: typing.SupportsInt | typing.SupportsIndex, index1: typing.SupportsInt | typing.SupportsIndex, rod2: typing.SupportsInt | typing.SupportsIndex, index2: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex, kt: typing.SupportsFloat | typing.SupportsIndex, nut: typing.SupportsFloat | typing.SupportsIndex, vector_or_matrix: numpy.ndarray) -> None:
        """
        FreeJoint | HingeJoint (normal_direction (3,)) | FixedJoint (rest rotation (3, 3)).
        """
    def add_laplace_filter(self, rod: typing.SupportsInt | typing.SupportsIndex, filter_order: typing.SupportsInt | typing.SupportsIndex) -> None:
        """
        LaplaceDissipationFilter of the given order.
        """
    def add_muscle_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, my_spline: numpy.ndarray, s: numpy.ndarray, period: typing.SupportsFloat | typing.SupportsIndex, wave_number: typing.SupportsFloat | typing.SupportsIndex, phase_shift: typing.SupportsFloat | typing.SupportsIndex, direction: numpy.ndarray, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        PyElastica MuscleTorques; my_spline and s (n_elems,) as PyElastica precomputes them.
        """
    def add_one_end_fixed(self, rod: typing.SupportsInt | typing.SupportsIndex, fixed_position: numpy.ndarray, fixed_directors: numpy.ndarray) -> None:
        """
        OneEndFixedBC: node 0 / element 0 held at the given position (3,) and directors (3, 3).
        """
    def add_rigid_body(self, shape: str, position: numpy.ndarray, velocity: numpy.ndarray, omega: numpy.ndarray, directors: numpy.ndarray, mass: typing.SupportsFloat | typing.SupportsIndex, inertia: numpy.ndarray, inv_inertia: numpy.ndarray, radius: typing.SupportsFloat | typing.SupportsIndex, length: typing.SupportsFloat | typing.SupportsIndex, name: str = '') -> int:
        """
        Add a free rigid body ('Cylinder' | 'Sphere'): position, velocity (3,) [m, m/s, lab], omega (3,) [rad/s, body frame], directors (3, 3) (rows d1, d2, d3), mass [kg], inertia and its inverse (3, 3) [kg·m², body frame], radius and length [m]. Returns its body index.
        """
    def add_rigid_body_endpoint_forces(self, body: typing.SupportsInt | typing.SupportsIndex, start_force: numpy.ndarray, end_force: numpy.ndarray, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        EndpointForces on a free rigid body: start_force, end_force (3,) [N, lab], both on its one node, ramped over ramp_up_time [s].
        """
    def add_rigid_body_endpoint_forces_sinusoidal(self, body: typing.SupportsInt | typing.SupportsIndex, start_force_mag: typing.SupportsFloat | typing.SupportsIndex, end_force_mag: typing.SupportsFloat | typing.SupportsIndex, ramp_up_time: typing.SupportsFloat | typing.SupportsIndex, normal: numpy.ndarray, roll: numpy.ndarray) -> None:
        """
        EndpointForcesSinusoidal on a free rigid body: magnitudes [N], ramp_up_time [s], normal and roll (3,) as PyElastica's.
        """
    def add_rigid_body_gravity(self, body: typing.SupportsInt | typing.SupportsIndex, acc_gravity: numpy.ndarray) -> None:
        """
        GravityForces on a free rigid body: acc_gravity (3,) [m/s²].
        """
    def add_rigid_body_uniform_forces(self, body: typing.SupportsInt | typing.SupportsIndex, force: numpy.ndarray) -> None:
        """
        UniformForces on a free rigid body: force (3,) [N, lab] (PyElastica's end-node halves cancel it).
        """
    def add_rigid_body_uniform_torques(self, body: typing.SupportsInt | typing.SupportsIndex, torque: numpy.ndarray) -> None:
        """
        UniformTorques on a free rigid body: torque (3,) [N·m, lab].
        """
    def add_ring_boundary(self, rod: typing.SupportsInt | typing.SupportsIndex) -> None:
        """
        Ghost synchronisation of a ring rod stored padded (n + 2 elements); call after every other constraint and damper of the system is added.
        """
    def add_rod(self, position: numpy.ndarray, directors: numpy.ndarray, radius: numpy.ndarray, density: numpy.ndarray, youngs_modulus: typing.SupportsFloat | typing.SupportsIndex, shear_modulus: typing.SupportsFloat | typing.SupportsIndex, alpha_c: typing.SupportsFloat | typing.SupportsIndex, rest_sigma: numpy.ndarray, rest_kappa: numpy.ndarray, shear_matrix: numpy.ndarray, bend_matrix: numpy.ndarray, name: str) -> int:
        """
        Add a rod from PyElastica-layout arrays ((3, n+1) positions, (3, 3, n) directors, ...); returns its index.
        """
    def add_rod_plane_contact(self, rod: typing.SupportsInt | typing.SupportsIndex, plane_origin: numpy.ndarray, plane_normal: numpy.ndarray, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        RodPlaneContact: plane origin (3,) [m], unit normal (3,), k [N/m], nu [N·s/m].
        """
    def add_rod_plane_contact_anisotropic(self, rod: typing.SupportsInt | typing.SupportsIndex, plane_origin: numpy.ndarray, plane_normal: numpy.ndarray, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex, slip_velocity_tol: typing.SupportsFloat | typing.SupportsIndex, static_mu_array: numpy.ndarray, kinetic_mu_array: numpy.ndarray) -> None:
        """
        RodPlaneContactWithAnisotropicFriction; mu arrays [forward, backward, sideways].
        """
    def add_rod_rigid_body_contact(self, rod: typing.SupportsInt | typing.SupportsIndex, shape: str, center: numpy.ndarray, directors: numpy.ndarray, radius: typing.SupportsFloat | typing.SupportsIndex, length: typing.SupportsFloat | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex, velocity_damping_coefficient: typing.SupportsFloat | typing.SupportsIndex, friction_coefficient: typing.SupportsFloat | typing.SupportsIndex, free_body: typing.SupportsInt | typing.SupportsIndex = -1) -> None:
        """
        RodCylinderContact / RodSphereContact with a static body: shape 'Cylinder' | 'Sphere', centre (3,) [m], directors (3, 3) (rows d1, d2, d3), radius and length [m], k [N/m], nu [N·s/m]; free_body >= 0: the free rigid body of that index (add_rigid_body), which then receives the reaction.
        """
    def add_rod_rod_contact(self, rod_one: typing.SupportsInt | typing.SupportsIndex, rod_two: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        RodRodContact between two rods: k [N/m], nu [N·s/m].
        """
    def add_rod_self_contact(self, rod: typing.SupportsInt | typing.SupportsIndex, k: typing.SupportsFloat | typing.SupportsIndex, nu: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        RodSelfContact of one rod: k [N/m], nu [N·s/m].
        """
    def add_slender_body_theory(self, rod: typing.SupportsInt | typing.SupportsIndex, dynamic_viscosity: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        SlenderBodyTheory drag with dynamic viscosity [Pa s].
        """
    def add_spline_muscle_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, n_control_points: typing.SupportsInt | typing.SupportsIndex, base_length: typing.SupportsFloat | typing.SupportsIndex, torque_scale: typing.SupportsFloat | typing.SupportsIndex, component: typing.SupportsInt | typing.SupportsIndex, max_rate: typing.SupportsFloat | typing.SupportsIndex) -> int:
        """
        MuscleTorquesWithVaryingBetaSplines; returns the offset of its control points in the system input vector (see set_inputs).
        """
    def add_uniform_forces(self, rod: typing.SupportsInt | typing.SupportsIndex, total_force: numpy.ndarray) -> None:
        """
        UniformForces with total force (lab, [N]).
        """
    def add_uniform_torques(self, rod: typing.SupportsInt | typing.SupportsIndex, total_torque: numpy.ndarray) -> None:
        """
        UniformTorques with total torque (lab, [N·m]).
        """
    def advance(self, n_steps: typing.SupportsInt | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, pefrl: bool = False) -> float:
        """
        Run n_steps steps in C++ with the GIL released; returns the time. Call refresh_constants first if the rods' constant arrays may have been written, and update_radius after it if the radius is read.
        """
    def body_view(self, body: typing.SupportsInt | typing.SupportsIndex, name: str) -> numpy.ndarray:
        """
        Zero-copy numpy view of a free rigid body's array ((3, 1) or (3, 3, 1)).
        """
    def check_time_step(self, dt: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        ValueError if a damper was built for another time step.
        """
    def constrain_after_restart(self, time: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        Constraints' values then rates at time [s], then every damper once (load_state).
        """
    def finalize(self) -> None:
        """
        Apply the constraints once (values, then rates) and freeze the configuration.
        """
    def flush(self) -> None:
        """
        Run the held steps (see step).
        """
    def hold_steps_while_unshared(self, views: list) -> None:
        """
        Let `step` hold PositionVerlet steps back (no free rigid bodies, no Python forcing) while each array in views (distinct objects, each passed once) has no reference beyond those it has now. The caller makes every Python read or write of the state call flush first; a reference Python code keeps to an array (or a view of it) stops the holding.
        """
    def recompute_geometry(self) -> None:
        """
        Lengths, tangents, dilatations, strains and radius from the current positions and directors (PyElastica evaluates them when finalize builds its memory block).
        """
    def refresh_constants(self) -> None:
        """
        Re-derive the engine's caches from the rods' constant arrays (mass, inertia, shear/bend matrices, rest lengths) where they changed since the last call.
        """
    def set_inputs(self, u: numpy.ndarray) -> None:
        """
        Control points of all spline muscle forcings (n_inputs,).
        """
    def stable_dt(self) -> float:
        """
        Estimate of the largest stable dt [s] (docs/theory/rod.md §9).
        """
    def step(self, time: typing.SupportsFloat | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, pefrl: bool = False, update_radius: bool = False) -> tuple[float, int, bool]:
        """
        One step of size dt [s] from time [s], then the radius if update_radius; returns (new time [s], round(new time / dt), held). held: the step is queued and runs, bit-identically, when a method of the engine next reads or writes the state (see hold_steps_while_unshared; flush runs it explicitly). The refresh_constants rule of advance applies.
        """
    def update_radius(self) -> None:
        """
        radius = sqrt(volume / lengths / π) of every rod, from the current lengths (what PyElastica recomputes in every internal-force evaluation).
        """
    def view(self, rod: typing.SupportsInt | typing.SupportsIndex, name: str) -> numpy.ndarray:
        """
        Zero-copy numpy view of a rod attribute in PyElastica layout.
        """
    @property
    def held_steps(self) -> int:
        """
        Number of steps held back (see step); reading it runs none.
        """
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
