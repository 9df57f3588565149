(* softstart tension-limit start: the command [N*m] rises at RISE from the holding torque; a PI loop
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
    CYCLE_S : LREAL := 0.0050000000000000001;
    RATE : LREAL := 2000.0;       (* the valve's rate limit [N*m/s] *)
    RISE : LREAL := 176.77669529663694;       (* the ramp's rate [N*m/s] *)
    R_M : LREAL := 0.10000000000000001;           (* drum radius [m] *)
    PHI_SET : LREAL := 1.0931830337090311;  (* the PI's setpoint over the holding tension *)
    KP : LREAL := 0.0;           (* [N*m/N] *)
    KI : LREAL := 0.0;           (* [N*m/(N*s)] *)
    HANDOVER : LREAL := 6.1067681208595159; (* [rad/s] *)
    U_MIN : LREAL := 0.0;
    U_MAX : LREAL := 4236.9286997629115;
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
