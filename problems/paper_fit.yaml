# The paper's crane to be calibrated on two measured abrupt starts (problems/measured/, made by
# scripts/make-fit-records from problems/paper.yaml, whose values are the truth). The rope, boom and soil
# values below are a designer's first guesses, each about a factor of 3 off; softstart fit replaces them.
name: paper_fit
description: >-
  The paper's crane (section 5.1) with guessed rope, boom and soil parameters, calibrated on two abrupt
  starts with logs of 1280 and 600 kg.

log:
  m_kg: 1280            # log mass m (per record below)
  f0: 0.9               # motion resistance coefficient f_0 (guess)
site:
  g_m_s2: 9.81
  lambda_rad: 0.0872
rope:
  alpha_rad: 0.109
  c_N_per_m: 1.2e+6     # rope stiffness c (guess)
  b_N_s_per_m: 1500     # rope damping b (guess)
boom:
  theta_rad: 0.2617
  m_n_kg: 364.5
  c_n_N_per_m: 4.5e+5   # boom stiffness at the pulley c_n (guess)
  b_n_N_s_per_m: 780    # boom damping b_n (guess)
drive:
  J_kg_m2: 1.938
  r_m: 0.1
  i_w: 39.77
  eta: 0.875
  omega_0_rad_s: 267.28
  omega_n_rad_s: 238.64
  M_n_Nm: 37.34
  M_p_Nm: 83.34
initial:
  S_k0_N: holding
simulation:
  t_end_s: 12.0
  dt_out_s: 0.001
  rtol: 1.0e-9
  atol: 1.0e-10
start:
  objective: minmax
  T_s: 1.0
  N: 100
  M: 4
  torque_rate_max_Nm_s: 2.0e+3
fit:
  records: [measured/paper_1280kg.csv, measured/paper_600kg.csv]
  # an abrupt start: the motor characteristic drives the model, and the measured torque is fitted like the
  # other channels (at 1 kHz a measured torque as input would miss how fast it rises in the first sample)
  input: abrupt
  per_record: {log.m_kg: [1280, 600]}
  parameters:
    rope.c_N_per_m: {lo: 1.0e+5, hi: 2.0e+6}
    rope.b_N_s_per_m: {lo: 10, hi: 5000}
    boom.c_n_N_per_m: {lo: 2.0e+5, hi: 5.0e+6}
    boom.b_n_N_s_per_m: {lo: 10, hi: 5000}
    log.f0: {lo: 0.2, hi: 1.2}
