lawn: plants
erf: pavement
