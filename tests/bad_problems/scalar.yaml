# softstart bad problem: a plain string
# expect-key: (top level)
just some text
