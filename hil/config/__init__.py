"""Configuration: YAML into frozen dataclasses, every problem reported at once.

- ``loader``: the generic loader (types, rules, variants, unknown keys), and the writer;
- ``scenario``: a scenario file (run, plant, payload, disturbances, reference, controller,
  drive);
- ``faults``: the fault specs (a scenario's ``faults:`` list, ``--fault KIND:key=value``).

May import: ``hil.errors``, ``hil.plant.disturbance`` (the disturbance parameters),
``controller``; PyYAML.
"""
