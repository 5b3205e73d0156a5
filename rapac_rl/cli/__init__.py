"""The command-line programs, one module each (the first six also ``python -m rapac_rl.<name>`` and
console scripts of pyproject.toml):

- :mod:`rapac_rl.cli.demos`: record expert demonstrations of any task family;
- :mod:`rapac_rl.cli.train`: train a base, or a method's checkpoint on it;
- :mod:`rapac_rl.cli.export`: copy trained checkpoints without their training state;
- :mod:`rapac_rl.cli.eval`: success rate versus inference delay;
- :mod:`rapac_rl.cli.estimation_eval`: success rate versus delay-estimation error;
- :mod:`rapac_rl.cli.serve`: serve a checkpoint's chunks over websockets;
- :mod:`rapac_rl.cli.profile`: a task family's defaults, for scripts;
- :mod:`rapac_rl.cli.kinetix_expert_eval`, :mod:`rapac_rl.cli.robomimic_expert_eval`: the experts' success rates;
- :mod:`rapac_rl.cli.kinetix_levels`: regenerate the packaged Kinetix scenes from the level files;
- :mod:`rapac_rl.cli.kinetix_pictures`: the Kinetix documentation pictures;
- :mod:`rapac_rl.cli.latency_proxy`: a latency-injecting proxy in front of a policy server.

Each reads the methods from :mod:`rapac_rl.methods` and the task families' defaults from
:mod:`rapac_rl.profiles`, and ends bad input in one line (:mod:`rapac_rl.arguments`).
"""
