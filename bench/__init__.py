"""bench: the virtual lab (robot models, instruments, experiments), the CLI and reports.

Depends on :mod:`calib`; never the reverse. Sub-packages: ``bench.robot``
(the A4, the MJCF builder, compliance, statics; ``models/a4.xml``),
``bench.static``, ``bench.dynamics``, ``bench.vibration``, ``bench.report``,
``bench.cli`` and ``bench.examples`` (the shipped A4 data set); see
docs/design.md.
"""

__all__: list[str] = []
