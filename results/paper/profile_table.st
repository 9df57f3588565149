(* softstart: 11-point start-up table of problems/paper.yaml, start time 1 s. After the last
   point the setpoint goes on rising at SOFTSTART_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)
   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.
   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.
   Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 909), (X := 20, Y := 916), (X := 40, Y := 927), (X := 80, Y := 949), (X := 100, Y := 974), (X := 170, Y := 1006), (X := 870, Y := 1006), (X := 900, Y := 997), (X := 920, Y := 1011), (X := 960, Y := 988), (X := 1000, Y := 1022)];
    (* rise of the setpoint after the last point [N*m/s] *)
    SOFTSTART_RATE_AFTER : INT := 2000;
END_VAR
