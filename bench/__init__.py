"""bench: the virtual lab (robot models, instruments, experiments), the CLI and reports.

Depends on :mod:`calib`; never the reverse.
"""
