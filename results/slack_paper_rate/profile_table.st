(* softstart: 11-point start-up table of problems/slack_paper_rate.yaml, start time 1.5 s. After the last
   point the setpoint goes on rising at SOFTSTART_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)
   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.
   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.
   Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 0), (X := 42, Y := 47), (X := 523, Y := 0), (X := 1068, Y := 1056), (X := 1125, Y := 1168), (X := 1150, Y := 1123), (X := 1194, Y := 1205), (X := 1219, Y := 1154), (X := 1306, Y := 1200), (X := 1362, Y := 1165), (X := 1500, Y := 909)];
    (* rise of the setpoint after the last point [N*m/s] *)
    SOFTSTART_RATE_AFTER : INT := 2000;
END_VAR
