# softstart bad sweep: a law that is not in the registry
# expect-key: law.optimum
problem: ../../problems/paper.yaml
law: optimum
grid:
  log.m_kg: [600, 1280]
