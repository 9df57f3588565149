# softstart bad sweep: an override key path that is not a key of a problem file
# expect-key: grid.log.mass_kg
problem: ../../problems/paper.yaml
grid:
  log.mass_kg: [600, 1280]
