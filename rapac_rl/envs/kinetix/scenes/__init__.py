"""The 12 packaged scene files (``<level>.json``), read by :func:`..scene.load_scene`.

A package of its own so that setuptools ships the files with the ``*.json`` package-data
rule; regenerate them with ``python -m rapac_rl.cli.kinetix_levels <kinetix levels dir>``.
"""
