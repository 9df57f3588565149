# softstart bad problem: not UTF-8 text
# expect-key: (file)
name: café
