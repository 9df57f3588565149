# softstart bad sweep: a study that does not exist
# expect-key: study
problem: ../../problems/paper.yaml
study: optimize
grid:
  log.m_kg: [600, 1280]
