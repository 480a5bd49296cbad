"""The vehicle's model in the horizontal plane (paper Eq. 1-5): parameters and math, no system.

This module holds two things:

* :class:`VehicleConfig` (with :class:`ThrusterConfig`), the typed, YAML-loadable vehicle
  parameters (``docs/vehicles.md`` describes the file field by field);
* the vehicle math helpers (:func:`rotation_matrix`, :func:`mass_matrix`,
  :func:`body_acceleration`, :func:`input_matrix_world`,
  :func:`unknown_dynamics_world`, ...) that the plant, controller, observer,
  estimators and allocation import, so every block uses one model of the vehicle.

The Drake system built on them is ``auv_drake.blocks.plant.OdinPlant``.

All helpers are scalar-generic: they accept floats or numpy arrays of
``float``, ``AutoDiffXd`` or ``symbolic.Expression`` and never branch on a
signal value (``pydrake.math`` functions, or Python's ``abs``, which every one
of those types has), so the plant can be converted with ``ToAutoDiffXd()`` and
``ToSymbolic()`` and linearised by Drake. Which form of the hydrodynamic force
they use is decided by the configuration alone: a vehicle with a diagonal
added-mass matrix and its centre of gravity at the body origin (ODIN) takes the
closed form :func:`diagonal_hydrodynamic_force`, any other the general matrix
products (Fossen 2011 §3, §6).

The closed forms :func:`kinematics`, :func:`relative_velocity_terms` and
:func:`diagonal_hydrodynamic_force` are plain arithmetic on scalars or arrays:
the plant evaluates them, and the extended Kalman filter's compiled kernels
(``auv_drake.model.ekf_kernels``) compile these very functions, so the filter's
nominal model and the plant share one source of each equation.

Sign conventions follow Fossen (2011), the paper's ref. [22]: the
hydrodynamic derivatives X_udot, Y_vdot, N_rdot, X_u, ... are negative
numbers; the parameters store their *magnitudes* (``added_mass_surge =
-X_udot > 0``, ``linear_drag_surge = -X_u >= 0``, the matrix ``added_mass =
-[[X_udot, X_vdot, X_rdot], [Y_udot, Y_vdot, Y_rdot], [N_udot, N_vdot, N_rdot]]``).
Body frame: x forward, y starboard, yaw positive from x towards y.
"""

import dataclasses
import math
import os
import pathlib
import re
from typing import Optional

import numpy as np
import yaml

from pydrake.common.containers import namedview
# Note: no `from __future__ import annotations` here: yaml_load_typed reads
# the dataclass field types at runtime and needs real types, not strings.
from pydrake.common.yaml import yaml_load_typed

from auv_drake.model.batch_math import (  # noqa: F401 (entry, transpose: the blocks' imports)
    abs_of, as_vector, components, cos_of, entry, matrix_of, matvec, sin_of, transpose,
    vector_of)
from auv_drake.model.validation import check_not_special_file, check_number, check_vector, \
    excerpt
from auv_drake.model.vehicle_checks import (  # noqa: F401 (AXIS_NAMES, ... re-exported)
    AXIS_NAMES, MAX_THRUSTERS, MAX_VEHICLE_PARAMETER, MIN_THRUSTERS, actuation_gaps,
    check_actuation, check_label, check_mass_matrix, check_thrusters)
from auv_drake.model.vehicle_checks import is_diagonal as _is_diagonal
from auv_drake.model.yaml_check import MAX_YAML_CHARACTERS, check_yaml_data, check_yaml_text

#: Thrust limit of a thruster whose vehicle gives none (ODIN's: ThrusterAllocationConfig), N.
DEFAULT_THRUST_LIMIT = 100.0
#: The default vehicle's name (ODIN's).
DEFAULT_VEHICLE_NAME = "odin"
#: The ``source`` of a vehicle file that gives none.
SOURCE_NOT_GIVEN = "not given"
#: Named view of the plant's continuous state [x, y, psi, u, v, r]:
#: x, y (m, world), psi (rad, yaw), u, v (m/s, body surge/sway), r (rad/s).
OdinState = namedview("OdinState", ["x", "y", "psi", "u", "v", "r"])

#: ODIN horizontal thruster matrix B (docs/paper.md §1): thrusts T1..T4 (N) to
#: body [X (N), Y (N), N (N m)]. Rows X, Y, N; yaw arm 0.356 m.
ODIN_THRUSTER_MATRIX = [
    [0.7071, -0.7071, -0.7071, 0.7071],
    [0.7071, 0.7071, -0.7071, -0.7071],
    [0.356, -0.356, 0.356, -0.356],
]


@dataclasses.dataclass
class ThrusterConfig:
    """One horizontal thruster: where it sits, where it pushes, how hard.

    Its column of B is ``[cos a, sin a, x sin a - y cos a]`` (a = ``direction``): the force of a
    unit positive thrust along the direction, and its moment about the body origin.
    """

    # A name unique within the vehicle (e.g. "T1", "front_port").
    name: str = ""
    # Position [x, y] of the thrust's point of action, m, body frame (x forward, y starboard).
    position: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # Direction of a positive thrust, degrees from body x towards body y (0: pushes forward,
    # 90: pushes to starboard).
    direction: float = 0.0
    # Largest forward (positive) thrust, N (> 0).
    forward_limit: float = DEFAULT_THRUST_LIMIT
    # Largest reverse thrust, N, a negative number (< 0): the thrust delivered at full reverse.
    reverse_limit: float = -DEFAULT_THRUST_LIMIT
    # Time constant of the thruster's first-order response, s (null: not given; the scenario's
    # thruster_dynamics default applies).
    time_constant: Optional[float] = None
    # Largest rate of change of the thrust, N/s (null: not given).
    rate_limit: Optional[float] = None
    # Thrust below which the propeller delivers nothing, N (>= 0; 0: none).
    deadband: float = 0.0

    def column(self) -> np.ndarray:
        """This thruster's column of B: [cos a, sin a, x sin a - y cos a]."""
        angle = math.radians(self.direction)
        # cos(pi / 2) is 6e-17, not 0: a thruster along an axis gets exact zeros.
        c, s = (0.0 if abs(value) < 1e-15 else value
                for value in (math.cos(angle), math.sin(angle)))
        x, y = (float(value) for value in self.position)
        return np.array([c, s, x * s - y * c])


@dataclasses.dataclass
class VehicleConfig:
    """Rigid-body, hydrodynamic and thruster parameters of a vehicle in the horizontal plane.

    The defaults are ODIN's. The paper defers its parameters to its ref. [30]; these are the
    documented assumptions of ``docs/paper.md`` §1 (the "where it comes from"
    column is quoted beside each field). All SI units. Hydrodynamic derivatives are stored as
    positive magnitudes, e.g. ``added_mass_surge = -X_udot``.

    The thruster matrix B comes from ``thrusters`` (each thruster's position and direction) or
    from the explicit ``thruster_matrix``; one of the two (neither: ODIN's published matrix).

    Derived quantities: :meth:`mass_matrix` (M = M_RB + M_A, 3x3),
    :meth:`thruster_matrix_array` (B, 3 x n), :meth:`thrust_bounds` and
    :meth:`thruster_geometry`. :meth:`validate` raises a ``ValueError`` naming the offending
    field.
    """

    # The vehicle's name (a plain label; the shipped files' names are their file names).
    name: str = DEFAULT_VEHICLE_NAME
    # One line saying where the figures come from (listed by `auv-drake vehicles`).
    source: str = ("ODIN (Chyba et al., Ocean Eng. 35, 2008); the documented assumptions of "
                   "docs/paper.md §1")
    # Vehicle mass m (kg). Source: Chyba et al., Ocean Eng. 35 (2008), ODIN.
    mass: float = 123.8
    # Yaw moment of inertia Iz (kg m^2) about the body origin. Source: Chyba et al. (2008);
    # 2/5 m R^2 = 4.46 as a sanity check.
    yaw_inertia: float = 5.72
    # Centre of gravity [x_g, y_g] in the body frame, m (ODIN: at the origin). A non-zero offset
    # enters M_RB and C_RB (Fossen 2011, §3.3).
    cg_offset: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # Hull radius R (m). Source: Chyba et al. (2008). Used for geometry only.
    hull_radius: float = 0.30
    # Hull length and width [L, W] for drawing, m (null: a sphere of hull_radius).
    hull_size: Optional[list[float]] = None
    # Surge added mass -X_udot (kg). Sphere: 0.5 rho (4/3) pi R^3,
    # rho = 1025 kg/m^3.
    added_mass_surge: float = 58.0
    # Sway added mass -Y_vdot (kg). Sphere, as surge.
    added_mass_sway: float = 58.0
    # Yaw added inertia -N_rdot (kg m^2). An ideal sphere displaces no fluid
    # in yaw, so 0.
    added_inertia_yaw: float = 0.0
    # The full added-mass matrix M_A = -[[X_udot, X_vdot, X_rdot], [Y_udot, Y_vdot, Y_rdot],
    # [N_udot, N_vdot, N_rdot]] (kg, kg m, kg m^2), symmetric; null: diag(added_mass_surge,
    # added_mass_sway, added_inertia_yaw). When given, its diagonal is those three fields.
    added_mass: Optional[list[list[float]]] = None
    # Linear surge drag -X_u (N s/m). Small regularising term (assumption).
    linear_drag_surge: float = 7.0
    # Linear sway drag -Y_v (N s/m). Small regularising term (assumption).
    linear_drag_sway: float = 7.0
    # Linear yaw drag -N_r (N m s). Thruster-housing drag estimate
    # (assumption).
    linear_drag_yaw: float = 0.7
    # Quadratic surge drag -X_u|u| (kg/m). 0.5 rho Cd pi R^2 with Cd = 0.5.
    quadratic_drag_surge: float = 72.5
    # Quadratic sway drag -Y_v|v| (kg/m). As surge.
    quadratic_drag_sway: float = 72.5
    # Quadratic yaw drag -N_r|r| (N m s^2). Thruster-housing drag estimate
    # (assumption).
    quadratic_drag_yaw: float = 2.0
    # Horizontal thruster matrix B given explicitly (3 x n, n >= 3; rows X (N), Y (N), N (N m);
    # columns thrusters 1..n). Null with ``thrusters``, which then build B; null without them:
    # ODIN's, ODIN_THRUSTER_MATRIX (its layout in public ODIN simulations, yaw arm 0.356 m).
    thruster_matrix: Optional[list[list[float]]] = None
    # With ``thruster_matrix``: each thruster's forward limit, N (> 0), and reverse limit, N
    # (< 0); null: the scenario's allocation.thrust_limits (100 N both ways by default).
    thrust_limits: Optional[list[float]] = None
    reverse_thrust_limits: Optional[list[float]] = None
    # The thrusters (at least 3): B from their positions and directions, and their limits.
    # Empty: ``thruster_matrix`` gives B.
    thrusters: list[ThrusterConfig] = dataclasses.field(default_factory=list)

    def is_diagonal(self) -> bool:
        """Whether M is diagonal: the centre of gravity at the body origin and no off-diagonal
        added mass (ODIN). The configuration, never a signal, picks the helpers' Coriolis form."""
        if any(value != 0.0 for value in self.cg_offset):
            return False
        return self.added_mass is None or _is_diagonal(self.added_mass)

    def added_mass_matrix(self) -> np.ndarray:
        """M_A (3x3, positive definite): ``added_mass``, or the diagonal of the three fields."""
        if self.added_mass is None:
            return np.diag([self.added_mass_surge, self.added_mass_sway, self.added_inertia_yaw])
        return np.array(self.added_mass, dtype=float)

    def rigid_body_mass_matrix(self) -> np.ndarray:
        """M_RB = [[m, 0, -m y_g], [0, m, m x_g], [-m y_g, m x_g, Iz]] (Fossen 2011, Eq. 3.44
        in the plane), Iz about the body origin."""
        m = self.mass
        x_g, y_g = (float(value) for value in self.cg_offset)
        return np.array([[m, 0.0, -m * y_g], [0.0, m, m * x_g],
                         [-m * y_g, m * x_g, self.yaw_inertia]])

    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A, 3x3: diag(m - X_udot, m - Y_vdot, Iz - N_rdot) for a diagonal
        vehicle (:meth:`is_diagonal`), else the full sum."""
        if self.is_diagonal():
            return np.diag(
                [
                    self.mass + self.added_mass_surge,
                    self.mass + self.added_mass_sway,
                    self.yaw_inertia + self.added_inertia_yaw,
                ]
            )
        return self.rigid_body_mass_matrix() + self.added_mass_matrix()

    def thruster_matrix_array(self, key: str = "VehicleConfig") -> np.ndarray:
        """B as a (3, n) float array, n >= 3: from ``thrusters`` (column i = [cos a_i, sin a_i,
        x_i sin a_i - y_i cos a_i]) or the explicit ``thruster_matrix`` (raises ValueError naming
        ``<key>.thruster_matrix`` if misshapen, or both keys if both are given)."""
        if self.thrusters:
            if self.thruster_matrix is not None:
                raise ValueError(
                    f"{key}.thrusters and {key}.thruster_matrix both give the thruster matrix "
                    "B: give one (thrusters builds B from their positions and directions)")
            return np.column_stack([thruster.column() for thruster in self.thrusters])
        if self.thruster_matrix is None:
            return np.array(ODIN_THRUSTER_MATRIX, dtype=float)
        try:
            B = np.array(self.thruster_matrix, dtype=float)
        except (TypeError, ValueError) as e:
            raise ValueError(
                f"{key}.thruster_matrix must be a 3 x n list of "
                f"numbers, got {excerpt(self.thruster_matrix)}"
            ) from e
        if B.ndim != 2 or B.shape[0] != 3 or B.shape[1] < MIN_THRUSTERS:
            raise ValueError(
                f"{key}.thruster_matrix must be 3 x n with n >= {MIN_THRUSTERS} (rows X, Y, N; "
                f"one column per thruster), got shape {B.shape}"
            )
        return B

    def num_thrusters(self) -> int:
        """n, the number of horizontal thrusters (B's columns)."""
        return self.thruster_matrix_array().shape[1]

    def thruster_names(self) -> list:
        """The thrusters' names: ``thrusters[i].name``, or T1..Tn for an explicit matrix."""
        if self.thrusters:
            return [thruster.name for thruster in self.thrusters]
        return [f"T{i + 1}" for i in range(self.num_thrusters())]

    def thrust_bounds(self):
        """(forward (n,), reverse (n,)) thrust limits in N, reverse negative, or None when the
        vehicle gives none (an explicit matrix without ``thrust_limits``)."""
        if self.thrusters:
            return (np.array([thruster.forward_limit for thruster in self.thrusters], float),
                    np.array([thruster.reverse_limit for thruster in self.thrusters], float))
        if self.thrust_limits is None:
            return None
        forward = np.array(self.thrust_limits, dtype=float)
        reverse = (-forward if self.reverse_thrust_limits is None
                   else np.array(self.reverse_thrust_limits, dtype=float))
        return forward, reverse

    def thruster_deadbands(self):
        """Each thruster's deadband, N (a list), or None when none has one (all 0, or an
        explicit matrix)."""
        deadbands = [float(thruster.deadband) for thruster in self.thrusters]
        return deadbands if any(deadbands) else None

    def thruster_geometry(self):
        """(positions (n, 2) m, directions (n,) rad) of the thrusters for drawing, or (None,
        None) for a vehicle given by an explicit matrix (the drawing then derives a line of
        action from B's columns)."""
        if not self.thrusters:
            return None, None
        positions = np.array([thruster.position for thruster in self.thrusters], dtype=float)
        angles = np.radians([thruster.direction for thruster in self.thrusters])
        return positions, np.asarray(angles, dtype=float)

    def validate(self, key: str = "VehicleConfig") -> None:
        """Raise ValueError naming the field (``<key>.<field>``) if a parameter is unusable."""
        check_label(f"{key}.name", self.name)
        if not isinstance(self.source, str):
            raise ValueError(f"{key}.source must be a string, got {excerpt(self.source)}")
        for name in SCALAR_FIELDS:
            check_number(f"{key}.{name}", getattr(self, name), -MAX_VEHICLE_PARAMETER,
                         maximum=MAX_VEHICLE_PARAMETER)
        for name in ("mass", "yaw_inertia", "hull_radius"):
            check_number(f"{key}.{name}", getattr(self, name), 0,
                         strict=True)
        for name in (
            "linear_drag_surge", "linear_drag_sway", "linear_drag_yaw",
            "quadratic_drag_surge", "quadratic_drag_sway",
            "quadratic_drag_yaw",
        ):
            check_number(
                f"{key}.{name}", getattr(self, name), 0,
                reason="it is the magnitude of a dissipative derivative",
            )
        check_vector(f"{key}.cg_offset", self.cg_offset, 2, "x_g, y_g",
                     minimum=-MAX_VEHICLE_PARAMETER, maximum=MAX_VEHICLE_PARAMETER)
        if self.hull_size is not None:
            check_vector(f"{key}.hull_size", self.hull_size, 2, "length, width", minimum=0,
                         strict=True, maximum=MAX_VEHICLE_PARAMETER)
        check_mass_matrix(self, key)
        check_thrusters(self, key)
        B = self.thruster_matrix_array(key)
        field = "thrusters" if self.thrusters else "thruster_matrix"
        if not np.all(np.isfinite(B)):
            raise ValueError(
                f"{key}.thruster_matrix must be finite, got "
                f"{excerpt(self.thruster_matrix)}"
            )
        check_actuation(B, f"{key}.{field}")

    @classmethod
    def from_yaml(
        cls, filename_or_text: "str | os.PathLike", own_vehicle: bool = False
    ) -> "VehicleConfig":
        """Load from a YAML file name or YAML text, then validate().

        Keys that are absent keep their defaults (ODIN's); ``added_mass`` without the three
        diagonal fields sets them from its diagonal (:func:`complete_vehicle`). ``own_vehicle``
        (a vehicle file, not ODIN's fields changed): a file without ``name`` is named after the
        file (:func:`file_label`), one without ``source`` has ``SOURCE_NOT_GIVEN``. An unknown
        key raises ValueError naming the key and the file (or "<text>").
        """
        if isinstance(filename_or_text, os.PathLike) or (
                isinstance(filename_or_text, str) and "\n" not in filename_or_text):
            check_not_special_file(f"VehicleConfig YAML file {os.fspath(filename_or_text)!r}",
                                   filename_or_text)
        is_file = isinstance(filename_or_text, os.PathLike) or (
            isinstance(filename_or_text, str)
            and "\n" not in filename_or_text
            and os.path.isfile(filename_or_text)
        )
        if not is_file and isinstance(filename_or_text, str) and (
            "\n" not in filename_or_text
            and filename_or_text.endswith((".yaml", ".yml"))
        ):
            raise ValueError(
                f"VehicleConfig YAML file not found: {filename_or_text!r}"
            )
        source = (
            f"file {os.fspath(filename_or_text)!r}" if is_file else "<text>"
        )
        if is_file and os.path.isdir(filename_or_text):
            raise ValueError(f"VehicleConfig YAML ({source}) is a folder")
        if is_file:
            with open(filename_or_text, "rb") as handle:
                text = check_yaml_text(handle.read(MAX_YAML_CHARACTERS + 1), source)
        else:
            text = check_yaml_text(filename_or_text, source)
        data = yaml.safe_load(text)
        if data is not None:
            try:
                check_yaml_data(data, cls, what="a VehicleConfig")
            except ValueError as e:
                raise ValueError(f"VehicleConfig YAML ({source}): {e}") from None
        try:
            vehicle = yaml_load_typed(schema=cls, data=text) if text.strip() else cls()
        except (RuntimeError, ValueError, TypeError) as e:
            raise ValueError(
                f"VehicleConfig YAML ({source}) could not be loaded: {e}"
            ) from e
        complete_vehicle(vehicle, data)
        if is_file and own_vehicle:
            given = data if isinstance(data, dict) else {}
            if "name" not in given:
                vehicle.name = file_label(filename_or_text)
            if "source" not in given:
                vehicle.source = SOURCE_NOT_GIVEN
        try:
            vehicle.validate()
        except ValueError as e:
            raise ValueError(f"{e} (from {source})") from e
        return vehicle


def file_label(path) -> str:
    """The name a vehicle file without ``name`` gets: its file name without the extension, each
    character a name may not hold replaced by ``_``."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", pathlib.Path(os.fspath(path)).stem)[:100]
    return stem if stem[:1].isalnum() else f"v{stem}"[:100]


#: The scalar fields of VehicleConfig (numbers range-checked by validate).
SCALAR_FIELDS = (
    "mass", "yaw_inertia", "hull_radius", "added_mass_surge", "added_mass_sway",
    "added_inertia_yaw", "linear_drag_surge", "linear_drag_sway", "linear_drag_yaw",
    "quadratic_drag_surge", "quadratic_drag_sway", "quadratic_drag_yaw")
#: The added-mass diagonal fields, in the order of M_A's diagonal.
ADDED_MASS_FIELDS = ("added_mass_surge", "added_mass_sway", "added_inertia_yaw")


def complete_vehicle(vehicle: VehicleConfig, data) -> VehicleConfig:
    """Fill what the YAML mapping ``data`` (the vehicle's keys as given) implies beyond the
    defaults: ``added_mass`` without any of the three diagonal fields sets them from its
    diagonal. ``vehicle`` is changed in place and returned."""
    if not isinstance(data, dict):
        return vehicle
    added = data.get("added_mass")
    if added is not None and not any(name in data for name in ADDED_MASS_FIELDS):
        try:
            diagonal = [float(added[i][i]) for i in range(3)]
        except (TypeError, ValueError, IndexError, KeyError):
            return vehicle   # validate() says what is wrong with it
        for name, value in zip(ADDED_MASS_FIELDS, diagonal):
            setattr(vehicle, name, value)
    return vehicle


# ---------------------------------------------------------------------------
# Vehicle math (scalar-generic; one vehicle or a batch: auv_drake.model.batch_math).
# ---------------------------------------------------------------------------


#: vehicle_matrices' cache: parameter values -> (M^-1, B, M^-1 B).
_VEHICLE_MATRICES = {}


def vehicle_matrices(vehicle: "VehicleConfig"):
    """(M^-1 (3x3), B (3 x n), M^-1 B (3 x n)) of ``vehicle``: ``np.linalg.inv(mass_matrix())``,
    ``thruster_matrix_array()`` and their product, computed once per parameter values (the
    arrays are shared and read-only)."""
    key = (vehicle.mass, vehicle.added_mass_surge, vehicle.added_mass_sway,
           vehicle.yaw_inertia, vehicle.added_inertia_yaw, tuple(vehicle.cg_offset),
           None if vehicle.added_mass is None else tuple(map(tuple, vehicle.added_mass)),
           None if vehicle.thruster_matrix is None else tuple(map(tuple, vehicle.thruster_matrix)),
           tuple((tuple(t.position), t.direction) for t in vehicle.thrusters))
    found = _VEHICLE_MATRICES.get(key)
    if found is None:
        M_inverse = np.linalg.inv(mass_matrix(vehicle))
        B = vehicle.thruster_matrix_array()
        found = (M_inverse, B, M_inverse @ B)
        for array in found:
            array.setflags(write=False)
        if len(_VEHICLE_MATRICES) < 256:
            _VEHICLE_MATRICES[key] = found
    return found


def rotation_matrix(psi) -> np.ndarray:
    """J(psi) = [[c, -s, 0], [s, c, 0], [0, 0, 1]], body to world (Eq. 1); for an (N,) batch of
    headings, the (N, 3, 3) batch as an EntryMatrix."""
    c = cos_of(psi)
    s = sin_of(psi)
    return matrix_of([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], psi)


def rotation_matrix_derivative(psi, r) -> np.ndarray:
    """Jdot = r dJ/dpsi = r [[-s, -c, 0], [c, -s, 0], [0, 0, 0]] (batched as rotation_matrix)."""
    c = cos_of(psi)
    s = sin_of(psi)
    return matrix_of(
        [[-s * r, -c * r, 0.0], [c * r, -s * r, 0.0], [0.0, 0.0, 0.0]], psi
    )


def mass_matrix(vehicle: VehicleConfig) -> np.ndarray:
    """M = M_RB + M_A, 3x3 float (Eq. 1): diag(m + Xa, m + Ya, Iz + Na) for a diagonal vehicle
    (``VehicleConfig.mass_matrix``)."""
    return vehicle.mass_matrix()


def kinematics(c, s, u, v, r):
    """eta_dot = J(psi) nu = (c u - s v, s u + c v, r), c, s = cos, sin psi: the three
    components (scalars of any type, or (N,) arrays)."""
    return c * u - s * v, s * u + c * v, r


def relative_velocity_terms(c, s, u, v, current_x, current_y):
    """(u_r, v_r, along, across) of nu_r = nu - J(psi)^T [V_cx, V_cy, V_cr]: along, across =
    J^T V_c's body x and y (scalars of any type, or (N,) arrays); r_r = r - V_cr."""
    along = c * current_x + s * current_y
    across = -s * current_x + c * current_y
    return u - along, v - across, along, across


def _relative_velocity_of(c, s, nu, current_world) -> np.ndarray:
    """nu_r of :func:`relative_velocity` from c, s = cos, sin psi."""
    u, v, r = components(as_vector(nu))
    current_x, current_y, current_r = components(as_vector(current_world))
    u_r, v_r, _, _ = relative_velocity_terms(c, s, u, v, current_x, current_y)
    return vector_of((u_r, v_r, r - current_r))


def relative_velocity(psi, nu, current_world) -> np.ndarray:
    """nu_r = nu - J(psi)^T V_c, body frame (Eq. 1); V_c world [Vx, Vy, 0]
    (:func:`relative_velocity_terms`)."""
    return _relative_velocity_of(cos_of(psi), sin_of(psi), nu, current_world)


def coriolis_rigid_body(vehicle: VehicleConfig, nu) -> np.ndarray:
    """C_RB(nu) (Fossen 2011, Eq. 3.60 in the plane), 3x3 (N x 3x3 for a batch): with x_g =
    y_g = 0 ``[[0, 0, -m v], [0, 0, m u], [m v, -m u, 0]]``; with a centre of gravity offset
    ``c13 = -m (x_g r + v)``, ``c23 = m (u - y_g r)``, ``[[0, 0, c13], [0, 0, c23], [-c13,
    -c23, 0]]``."""
    nu = as_vector(nu)
    u, v, r = components(nu)
    m = vehicle.mass
    if any(value != 0.0 for value in vehicle.cg_offset):
        x_g, y_g = (float(value) for value in vehicle.cg_offset)
        c13 = -m * (x_g * r + v)
        c23 = m * (u - y_g * r)
        return matrix_of([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]], u)
    return matrix_of(
        [[0.0, 0.0, -m * v], [0.0, 0.0, m * u], [m * v, -m * u, 0.0]], u
    )


def coriolis_added_mass(vehicle: VehicleConfig, nu_r) -> np.ndarray:
    """C_A(nu_r) (Fossen 2011, Eq. 6.43 in the plane), 3x3; Xud = -added_mass_surge < 0. With
    off-diagonal added mass (``added_mass``, symmetric): p = M_A nu_r, ``[[0, 0, -p2], [0, 0,
    p1], [p2, -p1, 0]]``, which is the diagonal form when M_A is diagonal."""
    u_r, v_r, r_r = components(as_vector(nu_r))
    if vehicle.added_mass is not None and not _is_diagonal(vehicle.added_mass):
        A = [[float(value) for value in row] for row in vehicle.added_mass]
        p1 = A[0][0] * u_r + A[0][1] * v_r + A[0][2] * r_r
        p2 = A[1][0] * u_r + A[1][1] * v_r + A[1][2] * r_r
        return matrix_of([[0.0, 0.0, -p2], [0.0, 0.0, p1], [p2, -p1, 0.0]], u_r)
    Xud = -vehicle.added_mass_surge
    Yvd = -vehicle.added_mass_sway
    return matrix_of(
        [
            [0.0, 0.0, Yvd * v_r],
            [0.0, 0.0, -Xud * u_r],
            [-Yvd * v_r, Xud * u_r, 0.0],
        ],
        u_r,
    )


def damping_matrix(vehicle: VehicleConfig, nu_r) -> np.ndarray:
    """D(nu_r) = -diag(Xu + Xuu|u_r|, Yv + Yvv|v_r|, Nr + Nrr|r_r|), 3x3.

    ``pydrake.math.abs`` is used so the matrix is defined for AutoDiffXd and
    Expression. Note: for AutoDiffXd, abs at exactly 0 reports derivative
    +1 (the x >= 0 branch); the quadratic drag *force* |u_r| u_r still has
    the correct zero derivative there, because its product-rule term is
    |0| * 1 + 0 * d|u_r| = 0.
    """
    u_r, v_r, r_r = components(as_vector(nu_r))
    d_surge = (vehicle.linear_drag_surge
               + vehicle.quadratic_drag_surge * abs_of(u_r))
    d_sway = (vehicle.linear_drag_sway
              + vehicle.quadratic_drag_sway * abs_of(v_r))
    d_yaw = (vehicle.linear_drag_yaw
             + vehicle.quadratic_drag_yaw * abs_of(r_r))
    return matrix_of(
        [[d_surge, 0.0, 0.0], [0.0, d_sway, 0.0], [0.0, 0.0, d_yaw]], u_r
    )


#: Index of each constant in :func:`hydrodynamic_parameters`.
MASS, ADDED_SURGE, ADDED_SWAY, LINEAR_SURGE, QUADRATIC_SURGE, LINEAR_SWAY, QUADRATIC_SWAY, \
    LINEAR_YAW, QUADRATIC_YAW = range(9)


def hydrodynamic_parameters(vehicle: VehicleConfig) -> tuple:
    """The constants :func:`diagonal_hydrodynamic_force` reads, floats: (m, X_a, Y_a, X_u,
    X_uu, Y_v, Y_vv, N_r, N_rr), the mass, the added masses as the vehicle gives them and the
    linear and quadratic drag (magnitudes; indices ``MASS`` ... ``QUADRATIC_YAW``)."""
    return tuple(float(value) for value in (
        vehicle.mass, vehicle.added_mass_surge, vehicle.added_mass_sway,
        vehicle.linear_drag_surge, vehicle.quadratic_drag_surge, vehicle.linear_drag_sway,
        vehicle.quadratic_drag_sway, vehicle.linear_drag_yaw, vehicle.quadratic_drag_yaw))


def diagonal_hydrodynamic_force(hydro, u, v, r, u_r, v_r, r_r):
    """-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r written out for a diagonal vehicle
    (``VehicleConfig.is_diagonal``: diagonal added mass, centre of gravity at the origin), the
    three components: ``hydro`` the :func:`hydrodynamic_parameters`, nu = (u, v, r), nu_r =
    (u_r, v_r, r_r) scalars of any type or (N,) arrays. Plain arithmetic and ``abs``: the
    filter's kernels compile this function."""
    m, Xa, Ya = hydro[MASS], hydro[ADDED_SURGE], hydro[ADDED_SWAY]
    return (m * v * r + Ya * v_r * r_r
            - (hydro[LINEAR_SURGE] + hydro[QUADRATIC_SURGE] * abs(u_r)) * u_r,
            -m * u * r - Xa * u_r * r_r
            - (hydro[LINEAR_SWAY] + hydro[QUADRATIC_SWAY] * abs(v_r)) * v_r,
            (Xa - Ya) * u_r * v_r
            - (hydro[LINEAR_YAW] + hydro[QUADRATIC_YAW] * abs(r_r)) * r_r)


def hydrodynamic_force(vehicle: VehicleConfig, nu, nu_r) -> np.ndarray:
    """-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r: every body-frame force
    on the vehicle except thrust (Eq. 1), shape (3,) ((N, 3) for a batch).

    One diagonal vehicle (``VehicleConfig.is_diagonal``; any scalar type: the traced plant,
    AutoDiffXd, floats) takes the closed form :func:`diagonal_hydrodynamic_force`, the filter's
    own. Any other vehicle, and a batch of float rows, take the matrix products: for a diagonal
    vehicle these give the closed form's force to rounding (their yaw row adds C_RB's two
    cancelling entries), and the thruster-effectiveness estimator differentiates a batch's rows
    numerically, so their rounding is part of its results."""
    nu = as_vector(nu)
    nu_r = as_vector(nu_r)
    if nu.ndim == 1 and vehicle.is_diagonal():
        return vector_of(diagonal_hydrodynamic_force(
            hydrodynamic_parameters(vehicle), *components(nu), *components(nu_r)))
    return (
        matvec(-coriolis_rigid_body(vehicle, nu), nu)
        - matvec(coriolis_added_mass(vehicle, nu_r), nu_r)
        - matvec(damping_matrix(vehicle, nu_r), nu_r)
    )


def body_acceleration(vehicle: VehicleConfig, nu, nu_r, tau) -> np.ndarray:
    """nu_dot = M^-1 (tau - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r).

    Eq. 1 solved for nu_dot; tau is the body generalized force [X, Y, N].
    No current-acceleration term (Eq. 1 has none; the current is treated as
    slowly varying).
    """
    tau = as_vector(tau)
    M_inverse = vehicle_matrices(vehicle)[0]
    return matvec(M_inverse, tau + hydrodynamic_force(vehicle, nu, nu_r))


def input_matrix_world(vehicle: VehicleConfig, psi) -> np.ndarray:
    """G(eta) = J(psi) M^-1 B, 3 x n: thrust to world acceleration (Eq. 3); for an (N,) batch of
    headings, the (N, 3, n) batch as a ProductMatrix (J's EntryMatrix times M^-1 B)."""
    return rotation_matrix(psi) @ vehicle_matrices(vehicle)[2]


def unknown_dynamics_world(
    vehicle: VehicleConfig, eta, nu, current_world
) -> np.ndarray:
    """F of Eq. 3 without the fault term: eta_ddot - G(eta) thrust.

    F = J M^-1 (-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r) + Jdot nu,
    world frame, shape (3,) ((N, 3) for a batch). The fault contribution -J M^-1 B K sat(u) is
    not part of this oracle: the plant only sees delivered thrust.
    """
    eta = as_vector(eta)
    nu = as_vector(nu)
    psi = entry(eta, 2)
    nu_r = relative_velocity(psi, nu, current_world)
    M_inverse = vehicle_matrices(vehicle)[0]
    return (
        matvec(rotation_matrix(psi),
               matvec(M_inverse, hydrodynamic_force(vehicle, nu, nu_r)))
        + matvec(rotation_matrix_derivative(psi, entry(nu, 2)), nu)
    )


def world_velocity(state) -> np.ndarray:
    """eta_dot = J(psi) nu (Eq. 1, :func:`kinematics`) of a plant state [x, y, psi, u, v, r],
    (3,) or (N, 3)."""
    state = as_vector(state)
    psi = entry(state, 2)
    return vector_of(kinematics(cos_of(psi), sin_of(psi), *components(state[..., 3:])))


def kinetic_energy(vehicle: VehicleConfig, nu) -> float:
    """0.5 nu^T M nu (J), including the added-mass energy."""
    nu = as_vector(nu)
    return 0.5 * nu @ (mass_matrix(vehicle) @ nu)


def plant_state_derivatives(
    vehicle: VehicleConfig, state, thrust, current_world
) -> np.ndarray:
    """[eta_dot; nu_dot] of the plant (Eq. 1), shape (6,); scalar-generic. A batch: state
    (N, 6), thrust (N, n), current (N, 3) give (N, 6)."""
    state = as_vector(state)
    nu = state[..., 3:]
    psi = entry(state, 2)
    c, s = cos_of(psi), sin_of(psi)
    nu_r = _relative_velocity_of(c, s, nu, current_world)
    tau = matvec(vehicle_matrices(vehicle)[1], as_vector(thrust))
    eta_dot = vector_of(kinematics(c, s, *components(nu)))
    nu_dot = body_acceleration(vehicle, nu, nu_r, tau)
    return np.concatenate([eta_dot, nu_dot], axis=-1)
