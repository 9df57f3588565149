# softstart bad sweep: neither grid nor points
# expect-key: grid
problem: ../../problems/paper.yaml
study: simulate
