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

A rope that is slack at the start reads no holding tension: where the first reading is below ``TAUT`` times the
nominal log's steady tension S_ref, the law takes S_ref as its holding tension (the cap is then that of the
file's log, not of the log it pulls) and takes the slack up first. A PI loop on the drum encoder, its P on the
measurement (u = I - kp_take*w, I integrating ki_take*(w_take - w) while the command is above its minimum or the
drum slower than w_take), holds the drum at the take-up speed w_take = R/(c*r^2), the command from zero; its gains
J/TAKE_TAU and J/(4*TAKE_TAU^2) put a double pole at -1/(2*TAKE_TAU) on the free drum, without a zero, so the
drum does not overshoot w_take. A drum that meets the rope faster than 2R/(c*r^2) is thrown back by
it against a torque rising at R (docs/slack.md), and one that meets it at w_take snaps the rope by only
w_take*sqrt(J*c). Against the rope the loop's integral pulls the tension up; once the load cell reads
TAUT*S_ref, the slack is taken up, the integral starts again from zero for the tension's PI, and the ramp
starts from the command of that cycle.

State x_c = [command u (N*m), integral I (N*m), S_hold (N), started (0/1), taken up (0/1), handed over (0/1)].
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

HANDOVER = 0.98       # share of the steady drum speed at which the law hands over to the characteristic
TAUT = 0.05           # a reading below this share of the nominal steady tension: the rope is slack
TAKE_TAU = 0.05       # the take-up speed loop's time constant [s]
STATE = ("command_Nm", "integral_Nm", "holding_tension_N", "started", "taken_up", "handed_over")


def characteristic_peak(p) -> float:
    """The motor characteristic's largest drum torque over [0, omega_0/i_w] [N*m]: the commands' ceiling."""
    return float(np.max(p.motor_drum_torque(np.linspace(0.0, p.omega_0 / p.i_w, 2001))))


@dataclass(frozen=True)
class TensionLimit:
    """The law's constants: cycle [s], rate limit [N*m/s], drum radius [m], the cap phi, the tuned setpoint
    phi_set, ramp rate rise [N*m/s] and gains kp [N*m/N] and ki [N*m/(N*s)], hand-over drum speed [rad/s],
    command limits [N*m], the nominal steady tension S_ref [N], the take-up drum speed [rad/s] and its PI loop's
    gains [N*m/(rad/s)] and [N*m/rad], and the sensors' indices in y."""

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
    S_ref: float
    w_take: float
    kp_take: float
    ki_take: float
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
                   u_max=characteristic_peak(p), S_ref=ss["rope_tension_N"],
                   w_take=st.torque_rate_max / (p.c * p.r ** 2), kp_take=p.J / TAKE_TAU,
                   ki_take=p.J / (4 * TAKE_TAU ** 2), i_tension=settings.order.index("rope_tension_N"),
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
        taut = S >= TAUT * self.S_ref
        S_hold = ca.if_else(started, x[2], ca.if_else(taut, S, self.S_ref))
        u_prev = ca.if_else(started, x[0], ca.if_else(taut, self.r * S, 0.0))
        was_taken = x[4] > 0.5
        taken = ca.fmax(x[4], taut)
        ew = self.w_take - w
        floored = ca.logic_and(x[1] - self.kp_take * w <= self.u_min, ew < 0)  # the take-up's anti-windup
        take_integral = ca.if_else(floored, x[1], x[1] + self.ki_take * self.cycle * ew)
        du = self.rate * self.cycle
        cap = self.phi_set * S_hold
        e = cap - S
        handed = ca.fmax(x[5], w >= self.w_hand)
        ramp = u_prev + self.rise * self.cycle
        pi = self.r * cap + self.kp * e + x[1]
        u = ca.if_else(handed > 0.5, ramp, ca.fmin(ramp, pi))
        u = ca.if_else(taken > 0.5, u, take_integral - self.kp_take * w)
        u = ca.fmin(ca.fmax(u, u_prev - du), ca.if_else(taken > 0.5, ramp, u_prev + du))
        u = ca.fmin(ca.fmax(u, self.u_min), self.u_max)
        hold = ca.logic_or(handed > 0.5, ca.logic_and(pi >= ramp, e > 0))
        integral = ca.if_else(hold, x[1], x[1] + self.ki * self.cycle * e)
        integral = ca.if_else(taken < 0.5, take_integral, ca.if_else(ca.logic_and(started, ca.logic_not(was_taken)),
                                                                     0.0, integral))
        integral = ca.fmin(ca.fmax(integral, -self.u_max), self.u_max)
        return ca.Function("step", [x, y], [u, ca.vertcat(u, integral, S_hold, 1.0, taken, handed)],
                           ["x_c", "y"], ["u", "x_c_next"])

    def structured_text(self) -> str:
        """The law as an IEC 61131-3 function block (the same step, the constants as VAR CONSTANT)."""
        def num(v: float) -> str:
            return f"{v:.17g}" if "e" in f"{v:.17g}" or "." in f"{v:.17g}" else f"{v:.17g}.0"
        return f"""(* softstart tension-limit start: the command [N*m] rises at RISE from the holding torque; a PI loop
   on the load cell caps the rope tension at PHI_SET times the holding tension read at the first cycle
   (a slack rope, read below TAUT_N: the nominal log's steady tension S_REF_N; the slack is then taken up
   first, the drum held at W_TAKE by a PI loop of gains KP_TAKE (on the speed) and KI_TAKE, until the load
   cell reads TAUT_N);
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
    taken : BOOL := FALSE;
    handed : BOOL := FALSE;
    was_taken : BOOL;
    e_w : LREAL;
    take_integral : LREAL;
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
    S_REF_N : LREAL := {num(self.S_ref)};   (* the nominal log's steady rope tension [N] *)
    TAUT_N : LREAL := {num(TAUT * self.S_ref)};    (* a reading below it: the rope is slack [N] *)
    W_TAKE : LREAL := {num(self.w_take)};   (* the take-up drum speed [rad/s] *)
    KP_TAKE : LREAL := {num(self.kp_take)};  (* the take-up speed loop's gains [N*m/(rad/s)] *)
    KI_TAKE : LREAL := {num(self.ki_take)};  (* [N*m/rad] *)
    U_MIN : LREAL := {num(self.u_min)};
    U_MAX : LREAL := {num(self.u_max)};
END_VAR

IF NOT enable THEN
    started := FALSE;
    taken := FALSE;
    handed := FALSE;
    integral := 0.0;
    u := 0.0;
    command_Nm := 0.0;
    RETURN;
END_IF;
IF started THEN
    u_prev := u;
ELSIF tension_N >= TAUT_N THEN
    hold_N := tension_N;
    u_prev := R_M * tension_N;
ELSE
    hold_N := S_REF_N;
    u_prev := 0.0;
END_IF;
was_taken := taken;
IF tension_N >= TAUT_N THEN
    taken := TRUE;
END_IF;
e_w := W_TAKE - drum_speed_rad_s;
IF (integral - KP_TAKE * drum_speed_rad_s <= U_MIN) AND (e_w < 0.0) THEN
    take_integral := integral;
ELSE
    take_integral := integral + KI_TAKE * CYCLE_S * e_w;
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
IF taken THEN
    u := MIN(MAX(u, u_prev - RATE * CYCLE_S), ramp);
ELSE
    u := take_integral - KP_TAKE * drum_speed_rad_s;
    u := MIN(MAX(u, u_prev - RATE * CYCLE_S), u_prev + RATE * CYCLE_S);
END_IF;
u := MIN(MAX(u, U_MIN), U_MAX);
hold_integral := handed OR ((pi_Nm >= ramp) AND (e_N > 0.0));
IF NOT taken THEN
    integral := take_integral;
ELSIF started AND NOT was_taken THEN
    integral := 0.0;
ELSIF NOT hold_integral THEN
    integral := integral + KI * CYCLE_S * e_N;
END_IF;
integral := MIN(MAX(integral, -U_MAX), U_MAX);
started := TRUE;
command_Nm := u;
END_FUNCTION_BLOCK
"""
