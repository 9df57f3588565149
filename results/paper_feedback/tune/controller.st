(* softstart tension-limit start: the command [N*m] rises at RISE from the holding torque; a PI loop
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
    CYCLE_S : LREAL := 0.0050000000000000001;
    RATE : LREAL := 2000.0;       (* the valve's rate limit [N*m/s] *)
    RISE : LREAL := 176.77669529663694;       (* the ramp's rate [N*m/s] *)
    R_M : LREAL := 0.10000000000000001;           (* drum radius [m] *)
    PHI_SET : LREAL := 1.0931830337090311;  (* the PI's setpoint over the holding tension *)
    KP : LREAL := 0.0;           (* [N*m/N] *)
    KI : LREAL := 0.0;           (* [N*m/(N*s)] *)
    HANDOVER : LREAL := 6.1067681208595159; (* [rad/s] *)
    S_REF_N : LREAL := 9086.1793574796575;   (* the nominal log's steady rope tension [N] *)
    TAUT_N : LREAL := 454.30896787398291;    (* a reading below it: the rope is slack [N] *)
    W_TAKE : LREAL := 0.48995590396864269;   (* the take-up drum speed [rad/s] *)
    KP_TAKE : LREAL := 38.759999999999998;  (* the take-up speed loop's gains [N*m/(rad/s)] *)
    KI_TAKE : LREAL := 193.79999999999995;  (* [N*m/rad] *)
    U_MIN : LREAL := 0.0;
    U_MAX : LREAL := 4236.9286997629115;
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
