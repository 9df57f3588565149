(* softstart: 11-point start-up table of problems/slack_start.yaml, start time 1.5 s. After the last
   point the setpoint goes on rising at SOFTSTART_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)
   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.
   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.
   Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 0), (X := 41, Y := 43), (X := 136, Y := 2), (X := 340, Y := 15), (X := 398, Y := 237), (X := 456, Y := 340), (X := 673, Y := 994), (X := 701, Y := 1055), (X := 1324, Y := 1011), (X := 1396, Y := 991), (X := 1500, Y := 909)];
    (* rise of the setpoint after the last point [N*m/s] *)
    SOFTSTART_RATE_AFTER : INT := 4000;
END_VAR
