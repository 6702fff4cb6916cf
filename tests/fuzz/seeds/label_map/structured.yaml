field: bgt_fysiekvoorkomen
synonyms: false
labels:
  dirt: [139, 90, 43]
map:
  Onverhard: dirt
  erf: plants
