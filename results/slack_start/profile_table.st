(* softstart: 11-point start-up table of problems/slack_start.yaml, start time 1.5 s. After the last
   point the setpoint goes on rising at SOFTSTART_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)
   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.
   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.
   Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 0), (X := 51, Y := 44), (X := 141, Y := 2), (X := 321, Y := 4), (X := 388, Y := 255), (X := 680, Y := 751), (X := 725, Y := 797), (X := 883, Y := 1075), (X := 1228, Y := 1085), (X := 1377, Y := 1026), (X := 1500, Y := 909)];
    (* rise of the setpoint after the last point [N*m/s] *)
    SOFTSTART_RATE_AFTER : INT := 4000;
END_VAR
