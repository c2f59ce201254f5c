"""The KRC position loop of `systems.industrial_controller`, built from Drake's C++ systems.

Same law, same ports ("q_c", "state" in; "torque" out), nothing evaluated in Python per
plant step (the Python LeafSystem there is the reference implementation). The pieces:

1. latch: a discrete linear system at the interface period whose state is the command
   buffer [q_c(k), ..., q_c(k-D-1)] (newest first); its output is the increment per plant
   step of the segment being interpolated, (q_c(k-D) - q_c(k-D-1)) / N, N = T / h;
2. fine interpolation: an accumulator at the plant step h, r(n+1) = r(n) + u(n), whose
   output r(n) + u(n) is the linearly interpolated reference at t_n. With Drake's
   pre-update semantics (every discrete update at t reads the values before any update
   at t), the reference at t_k + j h is q_c(k-D-1) + j / N (q_c(k-D) - q_c(k-D-1)),
   j = 1..N, as in `interpolated_reference`: the dead time is unchanged;
3. the cascaded loop: v_ref = sat(Kp (q_ref - q), v_max),
   tau = sat(diag(M0) Kv (v_ref - v) + tau_hold(q) - d_hat, effort_limit), from
   Multiplexers, MatrixGains and Saturations; tau_hold from Drake's InverseDynamics in
   gravity-compensation mode;
4. the load-torque observer: a discrete linear system at h on v, the applied torque and
   tau_hold, the recursion of `observer_update` / `predict_velocity`.

The one difference to the reference: the inertia that scales the velocity loop is the
diagonal of M at a fixed nominal configuration (machine data, as on a real KRC) instead
of diag M(q) at every step: the velocity-loop bandwidth varies with the configuration
(the ramp lag 1 / Kp does not). Drake's InverseDynamics needs the whole plant's state:
the robot must be the plant's only model with joints.

The state (buffer, accumulator, observer) must be set from the arm's initial q with
`set_initial_state` (the default state holds the nominal configuration).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    Saturation,
)

from systems.industrial_controller import (
    IndustrialController,
    IndustrialControllerConfig,
    robot_joints,
)
from systems.interfaces import NUM_JOINTS
from systems.rates import DEFAULT_RATES

_I = np.eye(NUM_JOINTS)
_O = np.zeros((NUM_JOINTS, NUM_JOINTS))


@dataclass
class LinearMatrices:
    """x(n+1) = A x + B u, y = C x + D u."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def latch_matrices(dead_time_cycles: int, steps_per_cycle: int) -> LinearMatrices:
    """The command buffer (D + 2 rows of 6, newest first), shifted at every latch; output
    the increment per plant step of the segment interpolated next, rows D and D + 1."""
    rows = dead_time_cycles + 2
    n = rows * NUM_JOINTS
    A = np.eye(n, k=-NUM_JOINTS)
    B = np.zeros((n, NUM_JOINTS))
    B[:NUM_JOINTS] = _I
    C = np.zeros((NUM_JOINTS, n))
    C[:, (rows - 2) * NUM_JOINTS : (rows - 1) * NUM_JOINTS] = _I / steps_per_cycle
    C[:, (rows - 1) * NUM_JOINTS :] = -_I / steps_per_cycle
    return LinearMatrices(A, B, C, np.zeros((NUM_JOINTS, NUM_JOINTS)))


def accumulator_matrices() -> LinearMatrices:
    """r(n+1) = r(n) + u(n); output r(n) + u(n): the reference after this step's increment."""
    return LinearMatrices(_I.copy(), _I.copy(), _I.copy(), _I.copy())


def velocity_reference_gain(position_gain: float) -> np.ndarray:
    """[q_ref; q; v] -> Kp (q_ref - q)."""
    return position_gain * np.hstack([_I, -_I, _O])


def torque_gain(inertia_diag: np.ndarray, velocity_gain: float, actuator_v) -> np.ndarray:
    """[v_ref; q; v; tau_hold; d_hat] -> diag(M0) Kv (v_ref - v) + tau_hold - d_hat, in the
    order of the actuation port (row i is joint actuator_v[i])."""
    K = np.diag(np.asarray(inertia_diag, dtype=float)) * velocity_gain
    return np.hstack([K, _O, -K, _I, -_I])[np.asarray(actuator_v)]


def observer_matrices(
    inertia_diag: np.ndarray, dt: float, bandwidth: float, actuator_v
) -> LinearMatrices:
    """The load-torque observer with constant inertia, state [d_hat; v_predicted], input
    [q; v; tau (actuation-port order); tau_hold], output d_hat:
    d_hat+ = d_hat + g (diag(M0) (v - v_pred) / dt - d_hat), g = min(bandwidth dt, 1);
    v_pred+ = v + dt (tau - tau_hold) / diag(M0)."""
    M = np.diag(np.asarray(inertia_diag, dtype=float))
    M_inv = np.diag(1.0 / np.asarray(inertia_diag, dtype=float))
    g = min(bandwidth * dt, 1.0)
    to_v = _I[:, np.asarray(actuator_v)]  # actuation-port order -> joint order
    A = np.block([[(1.0 - g) * _I, -g * M / dt], [_O, _O]])
    B = np.block([[_O, g * M / dt, _O, _O], [_O, _I, dt * M_inv @ to_v, -dt * M_inv]])
    C = np.hstack([_I, _O])
    return LinearMatrices(A, B, C, np.zeros((NUM_JOINTS, 4 * NUM_JOINTS)))


def _linear(m: LinearMatrices, period: float) -> LinearSystem:
    return LinearSystem(m.A, m.B, m.C, m.D, period)


class DrakeIndustrialController(Diagram):
    """The KRC position loop from Drake primitives: in "q_c" (6), in "state" (12: q, v);
    out "torque" (6, actuation-port order).

    ``plant`` (finalized, the robot its only model with joints) gives the gravity torque,
    the limits and diag M at ``q_nominal`` (default: the plant's default positions).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        instance: ModelInstanceIndex,
        config: IndustrialControllerConfig | None = None,
        interface_period_s: float = DEFAULT_RATES.interface_period_s,
        q_nominal: np.ndarray | None = None,
        control_period_s: float | None = None,
    ):
        super().__init__()
        config = config or IndustrialControllerConfig()
        config.validate()
        if not interface_period_s > 0:
            raise ValueError(f"interface_period_s must be positive, got {interface_period_s}")
        dt = plant.time_step() if control_period_s is None else control_period_s
        if not dt > 0:
            raise ValueError(
                "DrakeIndustrialController needs control_period_s for a continuous plant, "
                f"got {control_period_s}"
            )
        steps = interface_period_s / dt
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                "the interface period must be a whole multiple of the control period, "
                f"got {interface_period_s} / {dt}"
            )
        joints = robot_joints(plant, instance)
        if plant.num_velocities() != NUM_JOINTS or plant.num_positions() != NUM_JOINTS:
            raise ValueError(
                "DrakeIndustrialController needs a plant whose only joints are the robot's "
                f"(InverseDynamics takes the whole state), got nq={plant.num_positions()}, "
                f"nv={plant.num_velocities()}; use implementation: python"
            )
        self._config = config
        self._period = float(interface_period_s)
        self._dt = float(dt)
        self._steps = round(steps)
        self._joints = joints
        scratch = plant.CreateDefaultContext()
        if q_nominal is not None:
            q_nominal = np.asarray(q_nominal, dtype=float)
            if q_nominal.shape != (NUM_JOINTS,):
                raise ValueError(f"q_nominal must have {NUM_JOINTS} entries, got {q_nominal}")
            plant.SetPositions(scratch, instance, q_nominal)
        self._q_nominal = plant.GetPositions(scratch, instance)
        self._inertia = np.diag(plant.CalcMassMatrix(scratch))[joints.v_index]

        builder = DiagramBuilder()
        n = NUM_JOINTS
        # Every consumer of the measured state, connected to the exported "state" input.
        state_inputs = []
        latch_m = latch_matrices(config.dead_time_cycles, self._steps)
        self._latch = builder.AddNamedSystem("latch", _linear(latch_m, self._period))
        self._accumulator = builder.AddNamedSystem(
            "fine_interpolation", _linear(accumulator_matrices(), self._dt)
        )
        builder.Connect(self._latch.get_output_port(), self._accumulator.get_input_port())

        if config.gravity_compensation:
            hold = builder.AddNamedSystem(
                "gravity_compensation",
                InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
            )
            state_inputs.append(hold.get_input_port_estimated_state())
            hold_out = hold.get_output_port_generalized_force()
        else:
            hold_out = builder.AddNamedSystem(
                "no_gravity_compensation", ConstantVectorSource(np.zeros(n))
            ).get_output_port()

        mux_v = builder.AddNamedSystem("velocity_loop_input", Multiplexer([n, 2 * n]))
        builder.Connect(self._accumulator.get_output_port(), mux_v.get_input_port(0))
        state_inputs.append(mux_v.get_input_port(1))
        k_p = builder.AddNamedSystem(
            "position_gain", MatrixGain(velocity_reference_gain(1.0 / config.time_constant_s))
        )
        builder.Connect(mux_v.get_output_port(), k_p.get_input_port())
        v_ref = k_p.get_output_port()
        if config.limit_speed:
            clip_v = builder.AddNamedSystem("speed_limit", Saturation(-joints.v_max, joints.v_max))
            builder.Connect(v_ref, clip_v.get_input_port())
            v_ref = clip_v.get_output_port()

        mux_tau = builder.AddNamedSystem("torque_input", Multiplexer([n, 2 * n, n, n]))
        builder.Connect(v_ref, mux_tau.get_input_port(0))
        state_inputs.append(mux_tau.get_input_port(1))
        builder.Connect(hold_out, mux_tau.get_input_port(2))
        k_v = builder.AddNamedSystem(
            "velocity_gain",
            MatrixGain(
                torque_gain(self._inertia, config.velocity_bandwidth_rad_s, joints.actuator_v)
            ),
        )
        builder.Connect(mux_tau.get_output_port(), k_v.get_input_port())
        torque = k_v.get_output_port()
        if config.limit_torque:
            limit = joints.effort_limit[joints.actuator_v]
            clip_tau = builder.AddNamedSystem("torque_limit", Saturation(-limit, limit))
            builder.Connect(torque, clip_tau.get_input_port())
            torque = clip_tau.get_output_port()

        self._observer = None
        if config.observer_bandwidth_rad_s > 0.0:
            m = observer_matrices(
                self._inertia, self._dt, config.observer_bandwidth_rad_s, joints.actuator_v
            )
            self._observer = builder.AddNamedSystem("load_observer", _linear(m, self._dt))
            mux_obs = builder.AddNamedSystem("observer_input", Multiplexer([2 * n, n, n]))
            state_inputs.append(mux_obs.get_input_port(0))
            builder.Connect(torque, mux_obs.get_input_port(1))
            builder.Connect(hold_out, mux_obs.get_input_port(2))
            builder.Connect(mux_obs.get_output_port(), self._observer.get_input_port())
            builder.Connect(self._observer.get_output_port(), mux_tau.get_input_port(3))
        else:
            zero = builder.AddNamedSystem("no_observer", ConstantVectorSource(np.zeros(n)))
            builder.Connect(zero.get_output_port(), mux_tau.get_input_port(3))

        builder.ExportInput(self._latch.get_input_port(), "q_c")
        builder.ExportInput(state_inputs[0], "state")
        for port in state_inputs[1:]:
            builder.ConnectInput("state", port)
        builder.ExportOutput(torque, "torque")
        builder.BuildInto(self)
        self._configure_default_state(self._q_nominal)

    @property
    def config(self) -> IndustrialControllerConfig:
        return self._config

    @property
    def interface_period_s(self) -> float:
        return self._period

    @property
    def effort_limit(self) -> np.ndarray:
        """Per joint (A1..A6), N·m."""
        return self._joints.effort_limit.copy()

    @property
    def v_max(self) -> np.ndarray:
        """Per joint (A1..A6), rad/s."""
        return self._joints.v_max.copy()

    @property
    def inertia_diag(self) -> np.ndarray:
        """diag M at the nominal configuration (A1..A6), kg·m²: the velocity-loop scale."""
        return self._inertia.copy()

    @property
    def q_nominal(self) -> np.ndarray:
        return self._q_nominal.copy()

    def _initial_states(self, q0: np.ndarray) -> list[tuple[LinearSystem, np.ndarray]]:
        q0 = np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (NUM_JOINTS,):
            raise ValueError(f"q0 must have {NUM_JOINTS} entries, got {q0}")
        out = [
            (self._latch, np.tile(q0, self._config.dead_time_cycles + 2)),
            (self._accumulator, q0),
        ]
        if self._observer is not None:
            out.append((self._observer, np.zeros(2 * NUM_JOINTS)))
        return out

    def _configure_default_state(self, q0: np.ndarray) -> None:
        for system, x0 in self._initial_states(q0):
            system.configure_default_state(x0)

    def set_initial_state(self, context: Context, q0: np.ndarray) -> None:
        """Hold the arm at rest at ``q0``: buffer and accumulator at q0, observer at zero.
        ``context`` is this controller's context (or the root context of its diagram)."""
        own = self.GetMyMutableContextFromRoot(context)
        for system, x0 in self._initial_states(q0):
            self.GetMutableSubsystemContext(system, own).SetDiscreteState(x0)


def make_industrial_controller(
    plant: MultibodyPlant,
    instance: ModelInstanceIndex,
    config: IndustrialControllerConfig | None = None,
    interface_period_s: float = DEFAULT_RATES.interface_period_s,
    q_nominal: np.ndarray | None = None,
) -> LeafSystem | Diagram:
    """The controller that ``config.implementation`` names ("drake" or "python")."""
    config = config or IndustrialControllerConfig()
    config.validate()
    if config.implementation == "python":
        return IndustrialController(plant, instance, config, interface_period_s)
    return DrakeIndustrialController(plant, instance, config, interface_period_s, q_nominal)
