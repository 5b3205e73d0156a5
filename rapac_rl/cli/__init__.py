"""The command-line programs, one module each (also ``python -m rapac_rl.<name>`` and the console
scripts of pyproject.toml):

- :mod:`rapac_rl.cli.demos`: record expert demonstrations of any task family;
- :mod:`rapac_rl.cli.train`: train a base, or a method's checkpoint on it;
- :mod:`rapac_rl.cli.export`: copy trained checkpoints without their training state;
- :mod:`rapac_rl.cli.eval`: success rate versus inference delay;
- :mod:`rapac_rl.cli.estimation_eval`: success rate versus delay-estimation error;
- :mod:`rapac_rl.cli.serve`: serve a checkpoint's chunks over websockets;
- :mod:`rapac_rl.cli.profile`: a task family's defaults, for scripts.

Each reads the methods from :mod:`rapac_rl.methods` and the task families' defaults from
:mod:`rapac_rl.profiles`, and ends bad input in one line (:mod:`rapac_rl.arguments`).
"""
