# softstart bad problem: a list instead of a mapping
# expect-key: (top level)
- log
- rope
