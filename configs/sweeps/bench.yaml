# The points of `crane-hil bench sweep`: 8 paper scenarios of 10 s (Fig. 4 at four payloads,
# AFSMC and SMC), the size of a point the overhead target is stated for.
name: bench
description: "8 points of 10 s: Fig. 4 at four payloads, AFSMC and SMC"
base: ../paper_fig4.yaml
variants: [afsmc, smc]
axes:
  - {key: payload.mass_kg, values: [1.0, 2.24, 3.5, 5.0]}
