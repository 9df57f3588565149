"""The ``tension-limit`` feedback law: the start a PLC programmer would write.

The command starts at the holding torque r*S_hold, S_hold the load cell's reading at the first cycle, and
rises at the ramp's rate ``rise`` (at most the valve's rate limit R). A PI loop on the load cell caps the rope
tension at its setpoint phi_set*S_hold (phi_set at most the cap phi): the command is min(ramp,
r*phi_set*S_hold + kp*e + I), e = phi_set*S_hold - S, and the integral I stands still while the ramp rather
than the PI sets the command and the tension is below its setpoint (anti-windup by conditional integration).
Once the drum encoder reads 98 % of the steady drum speed, the law hands over: the cap lets go and the command
rises on at its ramp rate, so the drum gets the motor's characteristic without a surge. The command never
moves faster than R, never leaves [start.torque_min_Nm, the characteristic's maximum]. A setpoint below the
cap and a ramp slower than the valve leave room for the overshoot of the rope and the boom that the PI, one
cycle late, cannot stop.

State x_c = [command u (N*m), integral I (N*m), S_hold (N), started (0/1), handed over (0/1)].
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

HANDOVER = 0.98       # share of the steady drum speed at which the law hands over to the characteristic
STATE = ("command_Nm", "integral_Nm", "holding_tension_N", "started", "handed_over")


def characteristic_peak(p) -> float:
    """The motor characteristic's largest drum torque over [0, omega_0/i_w] [N*m]: the commands' ceiling."""
    return float(np.max(p.motor_drum_torque(np.linspace(0.0, p.omega_0 / p.i_w, 2001))))


@dataclass(frozen=True)
class TensionLimit:
    """The law's constants: cycle [s], rate limit [N*m/s], drum radius [m], the cap phi, the tuned setpoint
    phi_set, ramp rate rise [N*m/s] and gains kp [N*m/N] and ki [N*m/(N*s)], hand-over drum speed [rad/s],
    command limits [N*m], and the sensors' indices in y."""

    cycle: float
    rate: float
    r: float
    phi: float
    phi_set: float
    rise: float
    kp: float
    ki: float
    w_hand: float
    u_min: float
    u_max: float
    i_tension: int
    i_speed: int
    n_y: int

    name = "tension-limit"

    @classmethod
    def of(cls, problem, settings, kp: float, ki: float, rise: float | None = None,
           phi_set: float | None = None) -> "TensionLimit":
        """The law for ``problem`` (its nominal steady state, rate limit and motor) with ``settings``'s cycle,
        sensors and cap; ``rise`` [N*m/s] defaults to the rate limit, ``phi_set`` to the cap."""
        p, st = problem.params, problem.start
        ss = p.steady
        phi = settings.cap(ss["log_speed_m_s"])
        return cls(cycle=settings.cycle, rate=st.torque_rate_max, r=p.r, phi=phi,
                   phi_set=phi if phi_set is None else float(phi_set),
                   rise=st.torque_rate_max if rise is None else float(rise), kp=float(kp), ki=float(ki),
                   w_hand=HANDOVER * ss["drum_speed_rad_s"], u_min=st.torque_min,
                   u_max=characteristic_peak(p), i_tension=settings.order.index("rope_tension_N"),
                   i_speed=settings.order.index("drum_speed_rad_s"), n_y=len(settings.sensors))

    @property
    def x0(self) -> np.ndarray:
        return np.zeros(len(STATE))

    @property
    def gains(self) -> dict:
        return {"kp_Nm_per_N": self.kp, "ki_Nm_per_N_s": self.ki, "rise_Nm_s": self.rise, "phi_set": self.phi_set}

    def step(self) -> ca.Function:
        """``step(x_c, y) -> (u, x_c_next)``: one cycle; u the drum torque command [N*m]."""
        x, y = ca.SX.sym("x_c", len(STATE)), ca.SX.sym("y", self.n_y)
        S, w = y[self.i_tension], y[self.i_speed]
        started = x[3] > 0.5
        S_hold = ca.if_else(started, x[2], S)
        u_prev = ca.if_else(started, x[0], self.r * S)
        du = self.rate * self.cycle
        cap = self.phi_set * S_hold
        e = cap - S
        handed = ca.fmax(x[4], w >= self.w_hand)
        ramp = u_prev + self.rise * self.cycle
        pi = self.r * cap + self.kp * e + x[1]
        u = ca.if_else(handed > 0.5, ramp, ca.fmin(ramp, pi))
        u = ca.fmin(ca.fmax(u, u_prev - du), ramp)
        u = ca.fmin(ca.fmax(u, self.u_min), self.u_max)
        hold = ca.logic_or(handed > 0.5, ca.logic_and(pi >= ramp, e > 0))
        integral = ca.if_else(hold, x[1], x[1] + self.ki * self.cycle * e)
        integral = ca.fmin(ca.fmax(integral, -self.u_max), self.u_max)
        return ca.Function("step", [x, y], [u, ca.vertcat(u, integral, S_hold, 1.0, handed)],
                           ["x_c", "y"], ["u", "x_c_next"])

    def structured_text(self) -> str:
        """The law as an IEC 61131-3 function block (the same step, the constants as VAR CONSTANT)."""
        def num(v: float) -> str:
            return f"{v:.17g}" if "e" in f"{v:.17g}" or "." in f"{v:.17g}" else f"{v:.17g}.0"
        return f"""(* softstart tension-limit start: the command [N*m] rises at RISE from the holding torque; a PI loop
   on the load cell caps the rope tension at PHI_SET times the holding tension read at the first cycle;
   at HANDOVER drum speed the cap lets go, the command rises on and the motor's characteristic takes over;
   the command never moves faster than RATE.
   Call once per cycle of CYCLE_S seconds. *)
FUNCTION_BLOCK SOFTSTART_TENSION_LIMIT
VAR_INPUT
    enable : BOOL;              (* TRUE from the start on; FALSE resets the block *)
    tension_N : LREAL;          (* load cell: rope tension [N] *)
    drum_speed_rad_s : LREAL;   (* drum encoder [rad/s] *)
END_VAR
VAR_OUTPUT
    command_Nm : LREAL;         (* drum torque command [N*m] *)
END_VAR
VAR
    u : LREAL := 0.0;
    integral : LREAL := 0.0;
    hold_N : LREAL := 0.0;
    started : BOOL := FALSE;
    handed : BOOL := FALSE;
    u_prev : LREAL;
    cap_N : LREAL;
    e_N : LREAL;
    ramp : LREAL;
    pi_Nm : LREAL;
    hold_integral : BOOL;
END_VAR
VAR CONSTANT
    CYCLE_S : LREAL := {num(self.cycle)};
    RATE : LREAL := {num(self.rate)};       (* the valve's rate limit [N*m/s] *)
    RISE : LREAL := {num(self.rise)};       (* the ramp's rate [N*m/s] *)
    R_M : LREAL := {num(self.r)};           (* drum radius [m] *)
    PHI_SET : LREAL := {num(self.phi_set)};  (* the PI's setpoint over the holding tension *)
    KP : LREAL := {num(self.kp)};           (* [N*m/N] *)
    KI : LREAL := {num(self.ki)};           (* [N*m/(N*s)] *)
    HANDOVER : LREAL := {num(self.w_hand)}; (* [rad/s] *)
    U_MIN : LREAL := {num(self.u_min)};
    U_MAX : LREAL := {num(self.u_max)};
END_VAR

IF NOT enable THEN
    started := FALSE;
    handed := FALSE;
    integral := 0.0;
    u := 0.0;
    command_Nm := 0.0;
    RETURN;
END_IF;
IF started THEN
    u_prev := u;
ELSE
    hold_N := tension_N;
    u_prev := R_M * tension_N;
END_IF;
cap_N := PHI_SET * hold_N;
e_N := cap_N - tension_N;
IF drum_speed_rad_s >= HANDOVER THEN
    handed := TRUE;
END_IF;
ramp := u_prev + RISE * CYCLE_S;
pi_Nm := R_M * cap_N + KP * e_N + integral;
IF handed THEN
    u := ramp;
ELSE
    u := MIN(ramp, pi_Nm);
END_IF;
u := MIN(MAX(u, u_prev - RATE * CYCLE_S), ramp);
u := MIN(MAX(u, U_MIN), U_MAX);
hold_integral := handed OR ((pi_Nm >= ramp) AND (e_N > 0.0));
IF NOT hold_integral THEN
    integral := integral + KI * CYCLE_S * e_N;
END_IF;
integral := MIN(MAX(integral, -U_MAX), U_MAX);
started := TRUE;
command_Nm := u;
END_FUNCTION_BLOCK
"""
