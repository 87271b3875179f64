"""crane-hil: the bench around the pure ``controller`` package.

Packages, from the bottom up; a module imports only from its own package and from the
floors below it (``tests/test_architecture.py`` checks every import, including the ones
inside functions):

    errors, paths, cycle   the exceptions, the repository's paths, the one clock
    plant/                 the crane FMU: build, runner, disturbances, what the drive does
    config/                YAML into frozen dataclasses; the scenario
    bus/                   CAN: frame codec from the DBC, transports, namespace, CAN log
    canopen/               CiA 301/402/406: profiles (cia301, cia402), network file, EDS, PDOs,
                           slave and master services
    rundir/                the run directory: table schemas, files, metrics, summaries
    drive/                 the plant's side of the wire: the simulated drive and encoder,
                           SYNC consumer, watchdog (never imported by control/)
    control/               the master's side: the controller node, its view of the
                           devices, the supervisor and the run's outcome
    recording/             Rerun: the recorder process, layouts, read back, viewer
    report/                PNG figures and tables of run directories
    runs/                  MIL, node assembly, node processes, the HIL orchestrator
    bench/                 benchmarks
    cli                    the ``crane-hil`` command

``recording`` and ``report`` import nothing of the bench but ``rundir`` (and ``errors``,
``paths``): reading results never loads fmpy or python-can.
"""
