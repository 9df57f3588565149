# A 1000-point sweep: the paper's optimal profile (T = 1 s) played on logs of 300 to 2500 kg on soils
# of resistance 0.3 to 0.9. softstart sweep sweeps/paper_mass_soil.yaml [--dask ADDRESS]
problem: ../problems/paper.yaml
study: simulate
law: optimal
grid:
  log.m_kg: {from: 300, to: 2500, points: 40}
  log.f0: {from: 0.3, to: 0.9, points: 25}
