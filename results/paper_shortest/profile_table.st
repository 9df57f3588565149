(* softstart: 11-point start-up table of problems/paper_shortest.yaml, start time 0.717 s. After the last
   point the setpoint goes on rising at SOFTSTART_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)
   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.
   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.
   Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 909), (X := 29, Y := 956), (X := 43, Y := 933), (X := 93, Y := 1025), (X := 115, Y := 1006), (X := 136, Y := 1049), (X := 172, Y := 1045), (X := 186, Y := 1046), (X := 581, Y := 1046), (X := 674, Y := 1043), (X := 717, Y := 1046)];
    (* rise of the setpoint after the last point [N*m/s] *)
    SOFTSTART_RATE_AFTER : INT := 2000;
END_VAR
