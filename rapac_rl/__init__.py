"""rapac_rl: delayed action-chunk execution for torchrl, RAPAC-DP and its baselines.

The library's folders, lowest first; each imports only from itself and the ones before it
(``tests/test_layering.py`` reads every import to keep it so):

1. ``atomic_files``, ``progress``, ``arguments``, ``extras``: small utilities, and ``profiles``, the task
   families' defaults (every value in one place, read by the envs and the commands alike);
2. ``results``: the evaluation's result records, tables and plots;
3. ``transforms``: the executor (:class:`~rapac_rl.transforms.DelayedActionChunk`), delay models;
4. ``policies``: chunk actors, the base generators, RAPAC's pathway, checkpoints;
5. ``data``: on-disk demonstration formats (each format's writer and reader together) and
   training samples;
6. ``baselines``: RTC and A2C2;
7. ``rollouts``: collectors reduced to episode records;
8. ``envs``: Kinetix (pymunk), RoboMimic (robosuite) and gym tasks, which read and write the
   ``data`` formats;
9. ``experts``: the MPPI and scripted experts that drive the ``envs``;
10. ``remote``: the policy server, its client and the wall-clock control loop.

The commands (``python -m rapac_rl.eval``, ``.train``, ...) sit above them all. Importing
``rapac_rl``, ``rapac_rl.transforms`` or ``rapac_rl.policies`` needs only the core install;
the benchmarks' simulators come with the extras (:mod:`rapac_rl.extras`).
"""

__version__ = "0.1.0"
