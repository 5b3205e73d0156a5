"""Side tuning of h17_unicycle's MPPI expert on the fixed port: success and steps over a few episodes per config."""
import sys, time
from dataclasses import replace
from rapac_rl.envs.kinetix import make_kinetix_env
from rapac_rl.experts import MPPIExpert, expert_config, run_episode
from rapac_rl.experts.config import CostConfig
from rapac_rl.experts.episodes import episode_seed
from rapac_rl.profiles import KINETIX

configs = {
    "default": expert_config("h17_unicycle"),
    "tilt2": replace(expert_config("h17_unicycle"), cost=replace(expert_config("h17_unicycle").cost, tilt=2.0)),
    "hold1": expert_config("h17_unicycle", hold=1),
    "s128i4": expert_config("h17_unicycle", samples=128, iterations=4),
    "h16": expert_config("h17_unicycle", horizon=16, hold=1),
}
def tilted(tilt, **planner):
    base = expert_config("h17_unicycle", **planner)
    return replace(base, cost=replace(base.cost, tilt=tilt))


for t in (1.0, 2.0, 4.0, 8.0):
    configs[f"tilt{t:g}"] = tilted(t)
configs["tilt2_s128"] = tilted(2.0, samples=128)
configs["tilt4_h48"] = tilted(4.0, horizon=48)
names = sys.argv[1].split(",")
episodes = int(sys.argv[2])
env = make_kinetix_env("h17_unicycle", seed=0, action_noise=KINETIX.action_noise)
for name in names:
    cfg = configs[name]
    expert = MPPIExpert(env, cfg)
    t = time.time(); out = []
    for e in range(episodes):
        ep = run_episode(env, expert, seed=episode_seed(0, e))
        out.append((ep.success, ep.steps))
    print(name, f"success {sum(s for s, _ in out)}/{episodes}", "steps", [n for _, n in out], f"{time.time()-t:.0f}s", flush=True)
