# softstart bad problem: an empty file
# expect-key: (top level)
