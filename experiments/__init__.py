"""The paper's tables, the benchmarks and the figures, as runnable modules.

Run every script as a module from the repository root, e.g.
``python -m experiments.tables.table10_comparison --quick`` or
``python -m experiments.run_all --only 4 5 10``:

- ``tables/``: one script per paper table (``tableNN_*.py``), each with the ``claim_*``
  verdicts that read its JSON;
- ``bench/``: benchmarks, the profile, the Mitsuba agreement check and the ablations;
- ``figures/``: the figure scripts and the colour-map export;
- ``lib/``: what they share: timing and output files (``common``), datasets, frames and
  the table writer (``tables``), captions and settings lines read off ``Settings``
  (``describe``), the claims' reader (``claims``), plotting (``plotting``) and the paper's
  values (``paper_values``, stored once in ``paper_values.json``).
"""
