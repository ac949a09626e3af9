"""The six FMUs of the heading loop. Each class is the FMI face of one plain model: its variable
table (names, units, meanings: the interface), how to build the model from the parameters, and one
step. The physics and control laws live in the model modules, not here.
"""
from __future__ import annotations

import math

from pythonfmu.enums import Fmi2Status

from . import FMU_NAMES
from .allocation import (Q_MIN, SOLVED, W_MAX, AllocatorParameters, QPAllocator, RudderOnlyAllocator,
                         RudderOnlyParameters)
from .fmu_base import (GE0, GT0, LE0, AuvSlave, calculated, inp, local, nominal_model,
                       nominal_model_variables, out,
                       param)
from .physics import (HULL_LENGTH, I_Z, N_RDOT, NPRIME_DELTA, RHO, ParameterError, VehicleModel,
                      rudder_coefficient)
from .pid import PIDController, PIDParameters
from .plant import PlantParameters, PlantState, YawPlant
from .planner import PlannerParameters
from .reference import REFERENCE_MODELS, ReferenceGenerator, ReferenceModelParameters, ReferenceParameters
from .smc import OBSERVER_BANDWIDTH_MAX, SMCParameters, SlidingModeController

# The models' defaults, written once in their dataclasses.
_V, _P, _X = VehicleModel(), PlantParameters(), PlantState()
_SMC, _PID, _QP, _RUDDER = SMCParameters(), PIDParameters(), AllocatorParameters(), RudderOnlyParameters()
_REF, _REFMODEL, _PLAN = ReferenceParameters(), ReferenceModelParameters(), PlannerParameters()

# Inputs of both heading controllers (the PID takes the same ones, so the two are interchangeable).
CONTROLLER_INPUTS = (
    inp("psi", 0.0, "rad", "Measured heading"),
    inp("r", 0.0, "rad/s", "Measured yaw rate"),
    inp("U", 0.4, "m/s", "Measured surge speed"),
    inp("psi_d", 0.0, "rad", "Desired heading"),
    inp("psi_d_dot", 0.0, "rad/s", "Desired yaw rate"),
    inp("psi_d_ddot", 0.0, "rad/s2", "Desired yaw acceleration"),
)

# Inputs and outputs of both allocators (the rudder-only baseline replaces the QP one).
ALLOCATOR_PORTS = (
    inp("tau_c", 0.0, "N.m", "Commanded yaw moment"),
    inp("U", 0.4, "m/s", "Measured surge speed"),
    out("delta_cmd", 0.0, "rad", "Rudder angle command"),
    out("u_bow_cmd", 0.0, "1", "Bow thruster command (normalised)"),
    out("tau_alloc", 0.0, "N.m", "Moment the commands give by the nominal model, B(U) u"),
    out("residual", 0.0, "N.m", "Unallocated moment tau_c - B(U) u"),
    out("solver_status", 1, None, "QP status (piqp: 1 solved, -1 max iterations, -2 primal "
                                  "infeasible, -3 dual infeasible, -8 numerics, -9 unsolved)"),
    out("iterations", 0, None, "QP solver iterations of the last step"),
)


class Plant(AuvSlave):
    description = ("AUV yaw plant (REMUS-100-like): speed-dependent damping and actuator "
                   "effectiveness, rudder and bow thruster with lag, rate limit and saturation, "
                   "surge-speed lag, sinusoidal disturbance; RK4 on an internal step")
    VARIABLES = (
        param("I_z", I_Z, "kg.m2", "Rigid-body yaw moment of inertia"),
        param("N_rdot", N_RDOT, "kg.m2", "Added yaw inertia (negative); m33 = I_z - N_rdot"),
        param("N_ur", _V.N_ur, "kg.m", "Linear yaw damping: d33 = -N_ur U - N_rr |r|", **LE0),
        param("N_rr", _V.N_rr, "kg.m2", "Quadratic (cross-flow) yaw damping", **LE0),
        param("rho", RHO, "kg/m3", "Water density", **GT0),
        param("L", HULL_LENGTH, "m", "Hull length", **GT0),
        param("Nprime_delta", NPRIME_DELTA, "1", "Rudder moment coefficient; N_uud = 0.5 rho L^3 N'_delta", **GE0),
        param("b0", _V.b0, "N.m", "Bow thruster moment at zero speed", **GE0),
        param("alpha", _V.alpha, "s2/m2", "Bow thruster decay: b_bow = b0 exp(-alpha U^2)", **GE0),
        param("delta_max", _V.delta_max, "rad", "Rudder amplitude limit", **GT0),
        param("delta_rate_max", _V.delta_rate_max, "rad/s", "Rudder rate limit", **GT0),
        param("T_delta", _P.T_delta, "s", "Rudder servo time constant", **GT0),
        param("u_bow_max", _V.u_bow_max, "1", "Bow thruster command limit", **GT0),
        param("u_bow_rate_max", _V.u_bow_rate_max, "1/s", "Bow thruster rate limit", **GT0),
        param("T_bow", _P.T_bow, "s", "Bow thruster time constant", **GT0),
        param("T_U", _P.T_U, "s", "Surge speed time constant (U follows U_cmd)", **GT0),
        param("A_d", _P.A_d, "N.m", "Disturbance amplitude: tau_dist = A_d sin(2 pi t / T_d + phase_d)", **GE0),
        param("T_d", _P.T_d, "s", "Disturbance period", **GT0),
        param("phase_d", _P.phase_d, "rad", "Disturbance phase"),
        param("psi0", _X.psi, "rad", "Initial heading"),
        param("r0", _X.r, "rad/s", "Initial yaw rate"),
        param("U0", _X.U, "m/s", "Initial surge speed", **GE0),
        param("delta0", _X.delta, "rad", "Initial rudder angle"),
        param("u_bow0", _X.u_bow, "1", "Initial bow thruster state"),
        param("h_max", _P.h_max, "s", "Largest internal RK4 step (the step is split evenly)", **GT0),
        calculated("m33", _V.m33, "kg.m2", "Total yaw inertia I_z - N_rdot"),
        calculated("N_uud", _V.N_uud, "kg/rad", "Rudder effectiveness coefficient 0.5 rho L^3 N'_delta"),
        inp("delta_cmd", 0.0, "rad", "Rudder angle command"),
        inp("u_bow_cmd", 0.0, "1", "Bow thruster command"),
        inp("U_cmd", 0.4, "m/s", "Commanded surge speed"),
        out("psi", 0.0, "rad", "Heading (not wrapped: continuous through +-180 deg)"),
        out("r", 0.0, "rad/s", "Yaw rate"),
        out("U", 0.4, "m/s", "Surge speed"),
        out("delta", 0.0, "rad", "Actual rudder angle"),
        out("u_bow", 0.0, "1", "Actual bow thruster state"),
        out("tau_act", 0.0, "N.m", "Actuator yaw moment b_rudder(U) delta + b_bow(U) u_bow"),
        out("tau_dist", 0.0, "N.m", "Disturbance yaw moment"),
        local("b_rudder", 0.0, "N.m/rad", "Rudder effectiveness at the current speed"),
        local("b_bow", 0.0, "N.m", "Bow thruster effectiveness at the current speed"),
        local("tau_damp", 0.0, "N.m", "Damping moment -d33(U, r) r"),
    )

    def make_model(self) -> YawPlant:
        self.m33 = self.I_z - self.N_rdot
        if not self.m33 > 0.0:
            raise ParameterError("m33", self.m33, "> 0 (m33 = I_z - N_rdot; N_rdot is negative)")
        self.N_uud = rudder_coefficient(self.rho, self.L, self.Nprime_delta)
        vehicle = VehicleModel(m33=self.m33, N_ur=self.N_ur, N_rr=self.N_rr, N_uud=self.N_uud,
                               b0=self.b0, alpha=self.alpha, delta_max=self.delta_max,
                               delta_rate_max=self.delta_rate_max, u_bow_max=self.u_bow_max,
                               u_bow_rate_max=self.u_bow_rate_max)
        params = PlantParameters(vehicle=vehicle, T_delta=self.T_delta, T_bow=self.T_bow, T_U=self.T_U,
                                 A_d=self.A_d, T_d=self.T_d, phase_d=self.phase_d, h_max=self.h_max)
        plant = YawPlant(params, PlantState(psi=self.psi0, r=self.r0, U=self.U0, delta=self.delta0,
                                            u_bow=self.u_bow0))
        self.publish(plant.outputs())
        return plant

    def step(self, t: float, h: float) -> None:
        self.model.step(t, h, self.delta_cmd, self.u_bow_cmd, self.U_cmd)
        self.publish(self.model.outputs())


SMC_MODEL = ("m33", "N_ur", "N_rr", "N_uud", "b0", "alpha", "delta_max", "u_bow_max")


class SMC(AuvSlave):
    description = ("Sliding-mode heading controller (corrected law): "
                   "tau_c = m33_hat (psi_d_ddot - lambda e_dot) + d33_hat r - K switch(s / phi)")
    VARIABLES = (
        param("lambda", _SMC.lam, "1/s", "Sliding surface slope: s = e_dot + lambda e (tunable)", tunable=True,
              **GT0),
        param("K", _SMC.K, "N.m", "Switching gain when gain_schedule = 'constant' (> 0 then; tunable)",
              tunable=True),
        param("K_factor", _SMC.K_factor, "1",
              "K = K_factor * tau_max_hat(U) when gain_schedule = 'tau_max' (> 0 then; tunable)", tunable=True),
        param("gain_schedule", _SMC.gain_schedule, None, "'constant' (K) or 'tau_max' (K_factor * tau_max_hat(U))"),
        param("phi", _SMC.phi, "rad/s", "Boundary layer width (tunable)", tunable=True, **GT0),
        param("switching", _SMC.switching, None, "Switching function: 'sign', 'sat' or 'tanh'"),
        param("observer_bandwidth", _SMC.observer_bandwidth, "rad/s",
              "Disturbance observer on the nominal model, d_hat_dot = L (d - d_hat), its estimate fed "
              "forward; 0: none (the paper's law)", min=0.0, max=OBSERVER_BANDWIDTH_MAX),
        param("T_act_hat", _SMC.T_act_hat, "s", "Observer: nominal actuator lag of the expected moment", **GT0),
        *nominal_model_variables(SMC_MODEL),
        *CONTROLLER_INPUTS,
        out("tau_c", 0.0, "N.m", "Commanded yaw moment tau_eq + tau_sw"),
        out("s", 0.0, "rad/s", "Sliding variable e_dot + lambda e"),
        out("e", 0.0, "rad", "Heading error ssa(psi - psi_d)"),
        out("tau_eq", 0.0, "N.m", "Equivalent control"),
        out("tau_sw", 0.0, "N.m", "Switching control -K switch(s / phi)"),
        local("e_dot", 0.0, "rad/s", "Heading error rate r - psi_d_dot"),
        local("K_eff", 0.0, "N.m", "Switching gain in use"),
        local("d_hat", 0.0, "N.m", "Disturbance observer's estimate fed forward (0 without it)"),
    )

    def make_model(self) -> SlidingModeController:
        return SlidingModeController(SMCParameters(
            lam=getattr(self, "lambda"), K=self.K, K_factor=self.K_factor, gain_schedule=self.gain_schedule,
            phi=self.phi, switching=self.switching, observer_bandwidth=self.observer_bandwidth, T_act_hat=self.T_act_hat, model=nominal_model(self, SMC_MODEL)))

    def retune(self, changed: dict[str, float]) -> None:
        fields = {"lambda": "lam"}  # the FMU's name -> SMCParameters'
        self.model.retune(**{fields.get(name, name): value for name, value in changed.items()})

    def step(self, t: float, h: float) -> None:
        o = self.model.compute(self.psi, self.r, self.U, self.psi_d, self.psi_d_dot, self.psi_d_ddot, h)
        self.tau_c, self.s, self.e, self.tau_eq, self.tau_sw = o.tau_c, o.s, o.e, o.tau_eq, o.tau_sw
        self.e_dot, self.K_eff, self.d_hat = o.e_dot, o.K_eff, o.d_hat


PID_MODEL = ("N_uud", "b0", "alpha", "delta_max", "u_bow_max")


class PID(AuvSlave):
    description = ("PID heading controller (paper's baseline): tau_c = -(Kp e + Ki int e + Kd e_dot), "
                   "conditional-integration anti-windup against tau_max_hat(U)")
    VARIABLES = (
        param("Kp", _PID.Kp, "N.m/rad", "Proportional gain (tunable)", tunable=True, **GE0),
        param("Ki", _PID.Ki, "N.m/(rad.s)", "Integral gain (tunable)", tunable=True, **GE0),
        param("Kd", _PID.Kd, "N.m.s/rad", "Derivative gain (on e_dot = r - psi_d_dot; tunable)", tunable=True,
              **GE0),
        *nominal_model_variables(PID_MODEL),
        *CONTROLLER_INPUTS,
        out("tau_c", 0.0, "N.m", "Commanded yaw moment"),
        out("e", 0.0, "rad", "Heading error ssa(psi - psi_d)"),
        local("integral", 0.0, "rad.s", "Integral of e"),
        local("tau_p", 0.0, "N.m", "Proportional part"),
        local("tau_i", 0.0, "N.m", "Integral part"),
        local("tau_d", 0.0, "N.m", "Derivative part"),
        local("windup_hold", False, None, "True while anti-windup holds the integrator"),
    )

    def make_model(self) -> PIDController:
        return PIDController(PIDParameters(Kp=self.Kp, Ki=self.Ki, Kd=self.Kd, model=nominal_model(self, PID_MODEL)))

    def retune(self, changed: dict[str, float]) -> None:
        self.model.retune(**changed)

    def step(self, t: float, h: float) -> None:
        o = self.model.compute(self.psi, self.r, self.U, self.psi_d, self.psi_d_dot, h)
        self.tau_c, self.e, self.integral = o.tau_c, o.e, o.integral
        self.tau_p, self.tau_i, self.tau_d, self.windup_hold = o.tau_p, o.tau_i, o.tau_d, o.windup_hold


ALLOCATOR_MODEL = ("N_uud", "b0", "alpha", "delta_max", "delta_rate_max", "u_bow_max", "u_bow_rate_max")


class _AllocatorSlave(AuvSlave):
    unsolved = 0  # steps whose QP was not solved: the first is logged, the count at terminate

    def step(self, t: float, h: float) -> None:
        a = self.model.allocate(self.tau_c, self.U, h)
        self.delta_cmd, self.u_bow_cmd, self.tau_alloc, self.residual = (
            a.delta_cmd, a.u_bow_cmd, a.tau_alloc, a.residual)
        self.solver_status, self.iterations = a.status, a.iterations
        if a.status != SOLVED:
            self.unsolved += 1
            if self.unsolved == 1:
                self.log(f"{self.instance_name}: the QP was not solved at t = {t:g} s (piqp status {a.status}, "
                         f"tau_c = {self.tau_c:.6g} N.m); the commands are the solver's last iterate. Later "
                         f"occurrences are counted, not logged", Fmi2Status.warning)

    def terminate(self):
        if self.unsolved:
            self.log(f"{self.instance_name}: the QP was not solved in {self.unsolved} steps", Fmi2Status.warning)


class Allocator(_AllocatorSlave):
    description = ("QP control allocation (piqp) of the yaw moment to rudder and bow thruster: "
                   "min W (B u - tau_c)^2 + u'Qu in normalised commands, amplitude and rate limits, "
                   "speed-dependent B(U)")
    VARIABLES = (
        param("W", _QP.W, "1/(N.m)2", "Weight of the moment error", min=1e-6, max=W_MAX),
        param("Q_rudder", _QP.Q_rudder, "1", "Weight of the normalised rudder command delta/delta_max",
              min=Q_MIN, max=1e6),
        param("Q_bow", _QP.Q_bow, "1", "Weight of the normalised bow command u_bow/u_bow_max", min=Q_MIN, max=1e6),
        *nominal_model_variables(ALLOCATOR_MODEL),
        param("delta0", 0.0, "rad", "Previous rudder command at the start"),
        param("u_bow0", 0.0, "1", "Previous bow command at the start"),
        *ALLOCATOR_PORTS,
    )

    def make_model(self) -> QPAllocator:
        params = AllocatorParameters(self.W, self.Q_rudder, self.Q_bow,
                                     nominal_model(self, ALLOCATOR_MODEL))
        return QPAllocator(params, self.delta0, self.u_bow0)


RUDDER_MODEL = ("N_uud", "delta_max", "delta_rate_max")


class RudderAllocator(_AllocatorSlave):
    description = ("Rudder-only allocation (the paper's SMC without CA): "
                   "delta_cmd = sat(tau_c / b_rudder(U)), rate limited; bow thruster at zero")
    VARIABLES = (
        *nominal_model_variables(RUDDER_MODEL),
        param("U_min", _RUDDER.U_min, "m/s", "Speed floor for dividing by b_rudder(U)", **GT0),
        param("delta0", 0.0, "rad", "Previous rudder command at the start"),
        *ALLOCATOR_PORTS,
    )

    def make_model(self) -> RudderOnlyAllocator:
        return RudderOnlyAllocator(RudderOnlyParameters(nominal_model(self, RUDDER_MODEL), self.U_min),
                               self.delta0)


REFERENCE_MODEL = ("m33", "N_ur", "N_rr", "N_uud", "b0", "alpha", "delta_max", "delta_rate_max", "u_bow_max",
                   "u_bow_rate_max")

# The Reference's profiles as numbers, beside its text tables: some FMI 2.0 tools pass no String
# parameter to an FMU (OMSimulator, docs/interop.md), so an exported system gives them this way.
TABLE_POINTS = 16
# prefix -> (its text table, the unit of its values, what it is, the text's value in that unit)
TABLES = {"heading": ("heading_table_deg", "rad", "Desired heading", math.pi / 180.0),
          "speed": ("speed_table", "m/s", "Commanded speed", 1.0)}


def table_variables(prefix: str) -> tuple:
    text, unit, what, _ = TABLES[prefix]
    return (param(f"{prefix}_points", 0, None, f"{what} profile as numbers: the breakpoints used of "
                  f"{prefix}_time_k, {prefix}_value_k (1..{TABLE_POINTS}); 0: the text table {text}",
                  min=0, max=TABLE_POINTS),
            *(param(f"{prefix}_time_{k}", 0.0, "s", f"{what} profile: time of breakpoint {k}")
              for k in range(1, TABLE_POINTS + 1)),
            *(param(f"{prefix}_value_{k}", 0.0, unit, f"{what} profile: value of breakpoint {k}")
              for k in range(1, TABLE_POINTS + 1)))


def portable_reference_parameters(parameters: dict) -> dict:
    """A Reference's parameters without Strings, for tools that pass none: each text table as its
    numeric twin, each text choice as its Boolean; what has no twin (a table longer than
    TABLE_POINTS) is left as it is."""
    from .reference import Profile
    out = dict(parameters)
    for prefix, (text, _, _, scale) in TABLES.items():
        if isinstance(out.get(text), str):
            profile = Profile.parse(out[text], text, scale=scale)  # the same doubles the FMU makes of it
            if len(profile.times) <= TABLE_POINTS:
                del out[text]
                out[f"{prefix}_points"] = len(profile.times)
                for k, (t, v) in enumerate(zip(profile.times, profile.values), 1):
                    out[f"{prefix}_time_{k}"], out[f"{prefix}_value_{k}"] = t, v
        choice = out.get(f"{prefix}_interpolation")
        if choice in ("previous", "linear"):
            del out[f"{prefix}_interpolation"]
            out[f"{prefix}_linear"] = choice == "linear"
    if out.get("reference_model") in REFERENCE_MODELS:
        out["planned_reference"] = out.pop("reference_model") == "planned"
    return out


class Reference(AuvSlave):
    description = ("Heading and speed reference from profile tables, with an optional third-order "
                   "reference model (Fossen) limiting the desired yaw rate and acceleration")
    VARIABLES = (
        param("heading_table_deg", _REF.heading_table_deg, None,
              "Desired heading profile, 'time_s heading_deg; ...' with strictly increasing times"),
        param("heading_interpolation", _REF.heading_interpolation, None, "'previous' (steps) or 'linear'"),
        param("speed_table", _REF.speed_table, None, "Commanded speed profile, 'time_s speed_m/s; ...'"),
        param("speed_interpolation", _REF.speed_interpolation, None, "'previous' (steps) or 'linear'"),
        *table_variables("heading"),
        *table_variables("speed"),
        param("heading_linear", False, None, "Interpolate the heading linearly (heading_interpolation = 'linear')"),
        param("speed_linear", False, None, "Interpolate the speed linearly (speed_interpolation = 'linear')"),
        param("planned_reference", False, None, "The planned reference (reference_model = 'planned')"),
        param("use_reference_model", _REF.use_reference_model, None, "Filter the heading through the reference model"),
        param("wn", _REFMODEL.wn, "rad/s", "Reference model natural frequency", **GT0),
        param("zeta", _REFMODEL.zeta, "1", "Reference model relative damping", **GT0),
        param("rate_max", _REFMODEL.rate_max, "rad/s", "Reference model yaw-rate limit", **GT0),
        param("accel_max", _REFMODEL.accel_max, "rad/s2", "Reference model yaw-acceleration limit", **GT0),
        param("psi0", _REF.psi0, "rad", "Where a reference model starts: the vehicle's initial heading (the plant's psi0)"),
        param("reference_model", _REF.reference_model, None,
              f"{' or '.join(map(repr, REFERENCE_MODELS))}: the third-order filter, or the fastest turn of the "
              "nominal model at the predicted speed, planned at each new target (with the margins below)"),
        param("authority_margin", _PLAN.authority_margin, "1",
              "planned: share of the authority tau_max_hat(U) the path demands", **GT0),
        param("jerk_margin", _PLAN.jerk_margin, "1",
              "planned: share of the actuators' moment slew rate the path demands", **GT0),
        param("T_U_hat", _PLAN.T_U_hat, "s", "planned: nominal surge lag, predicting the speed from U_cmd", **GT0),
        param("T_delta_hat", _PLAN.T_delta_hat, "s", "planned: nominal rudder lag (the feed-forward's lead)", **GT0),
        param("T_bow_hat", _PLAN.T_bow_hat, "s", "planned: nominal bow thruster lag (the feed-forward's lead)", **GT0),
        param("governor_gain", _PLAN.governor_gain, "1/rad",
              "planned: the path's clock slows by this per rad the measured heading lags behind the path "
              "(input psi must be connected); 0: open loop", min=0.0, max=1e3),
        param("governor_deadband", _PLAN.governor_deadband, "rad", "planned: lag that leaves the clock at full speed",
              min=0.0, max=3.2),
        param("governor_rate_min", _PLAN.governor_rate_min, "1", "planned: the slowest clock rate", min=0.01, max=1.0),
        param("governor_T", _PLAN.governor_T, "s", "planned: time constant of the clock rate", **GT0),
        *nominal_model_variables(REFERENCE_MODEL),
        inp("psi", 0.0, "rad", "Measured heading, read only by the planned reference's governor"),
        out("psi_d", 0.0, "rad", "Desired heading"),
        out("psi_d_dot", 0.0, "rad/s", "Desired yaw rate"),
        out("psi_d_ddot", 0.0, "rad/s2", "Desired yaw acceleration"),
        out("U_cmd", 0.4, "m/s", "Commanded surge speed"),
    )

    def make_model(self) -> ReferenceGenerator:
        model = ReferenceModelParameters(wn=self.wn, zeta=self.zeta, rate_max=self.rate_max,
                                         accel_max=self.accel_max)
        planner = PlannerParameters(authority_margin=self.authority_margin, jerk_margin=self.jerk_margin,
                                    T_U_hat=self.T_U_hat, T_delta_hat=self.T_delta_hat, T_bow_hat=self.T_bow_hat,
                                    governor_gain=self.governor_gain, governor_deadband=self.governor_deadband,
                                    governor_rate_min=self.governor_rate_min, governor_T=self.governor_T,
                                    model=nominal_model(self, REFERENCE_MODEL))
        # the numeric tables hold their values in the FMU's units already (rad, m/s)
        ref = ReferenceGenerator(ReferenceParameters(
            heading_table_deg=self.heading_table_deg, speed_table=self.speed_table,
            heading_points=self._points("heading"), speed_points=self._points("speed"),
            heading_interpolation="linear" if self.heading_linear else self.heading_interpolation,
            speed_interpolation="linear" if self.speed_linear else self.speed_interpolation,
            use_reference_model=bool(self.use_reference_model),
            reference_model="planned" if self.planned_reference else self.reference_model,
            psi0=self.psi0, model=model, planner=planner))
        self.psi_d, self.psi_d_dot, self.psi_d_ddot, self.U_cmd = ref.initial()
        return ref

    def _points(self, prefix: str) -> tuple:
        """The numeric table ``prefix`` as ((t, value), ...); () when it is not used."""
        n, text = getattr(self, f"{prefix}_points"), TABLES[prefix][0]
        if not 0 <= n <= TABLE_POINTS:
            raise ParameterError(f"{prefix}_points", n, f"0 (the text table {text}) .. {TABLE_POINTS}")
        if n and text in self.strings_set_by_host:  # even when set to its default text
            raise ParameterError(f"{prefix}_points", n, f"0 when {text} is set ({getattr(self, text)!r}): "
                                                        "give the profile one way")
        return tuple((getattr(self, f"{prefix}_time_{k}"), getattr(self, f"{prefix}_value_{k}"))
                     for k in range(1, n + 1))

    def step(self, t: float, h: float) -> None:
        self.psi_d, self.psi_d_dot, self.psi_d_ddot, self.U_cmd = self.model.step(t, h, self.psi)


ALL_FMUS = tuple(globals()[name] for name in FMU_NAMES)
