(* softstart: 11-point start-up table of problems/paper_shortest.yaml, start time 0.716859 s, then the motor
   characteristic. For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT;
   Y rounded to INT. Generated; do not edit by hand. *)
VAR_GLOBAL CONSTANT
    (* drum torque setpoint [N*m] *)
    SOFTSTART_TORQUE : ARRAY[0..10] OF POINT := [(X := 0, Y := 909), (X := 29, Y := 956), (X := 43, Y := 933), (X := 93, Y := 1025), (X := 115, Y := 1006), (X := 136, Y := 1049), (X := 172, Y := 1045), (X := 186, Y := 1046), (X := 581, Y := 1046), (X := 674, Y := 1043), (X := 717, Y := 1046)];
END_VAR
