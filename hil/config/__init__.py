"""Configuration: YAML into frozen dataclasses, every problem reported at once.

- ``loader``: the generic loader (types, rules, variants, unknown keys), and the writer;
- ``scenario``: a scenario file (run, plant, payload, disturbances, reference, controller,
  drive).

May import: ``hil.errors``, ``hil.plant.disturbance`` (the disturbance parameters),
``controller``; PyYAML.
"""
