"""What a run did: its limits, its files, its figures and its animation.

- :mod:`~projik.report.limits`: joint ranges, speeds and obstacles against a run's history.
- :mod:`~projik.report.results`: ``trajectory.csv`` and ``summary.json``.
- :mod:`~projik.report.plots`: the four figures.
- :mod:`~projik.report.viewer`: the Meshcat animation, offline or live.
"""
