"""``python -m rapac_rl.serve``: serve a trained checkpoint's chunks over websockets (msgpack messages).

Any checkpoint :func:`~rapac_rl.methods.load_actor` rebuilds: a base (served as Naive, or
with ``--rtc`` as RTC), RAPAC-DP and its ablations, A2C2 (its base chunks; the per-step
correction runs on the robot). The wire format is :mod:`rapac_rl.remote.protocol`; drive
it with :class:`rapac_rl.remote.RemoteControlLoop` or ``python -m rapac_rl.eval --remote``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, fail, one_line_errors


def build_parser() -> argparse.ArgumentParser:
    from rapac_rl.remote.protocol import MAX_REQUEST_BYTES

    parser = ArgumentParser(prog="python -m rapac_rl.serve", description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True, help="a final.pt written by python -m rapac_rl.train")
    parser.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: %(default)s)")
    parser.add_argument("--port", type=int, default=8000, help="port (default: %(default)s; 0 picks a free one)")
    parser.add_argument("--rtc", choices=("soft", "hard"), default=None,
                        help="serve a base checkpoint with RTC guidance and this prefix mask")
    parser.add_argument("--execute", type=int, default=None,
                        help="RTC's execute horizon K (default: the task family's, as python -m rapac_rl.eval)")
    parser.add_argument("--noise-scale", type=float, default=None,
                        help="scale of the sampler's initial noise (default: the task family's, as python -m "
                        "rapac_rl.eval)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the sampler's noise generator (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: %(default)s)")
    parser.add_argument("--max-request-bytes", type=int, default=MAX_REQUEST_BYTES,
                        help="larger requests get an error reply (default: %(default)s)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not args.checkpoint.is_file():
        raise fail(f"--checkpoint {args.checkpoint} is not a file")
    if args.max_request_bytes < 1:
        raise fail(f"--max-request-bytes must be >= 1, got {args.max_request_bytes}")
    import torch

    from rapac_rl.baselines.rtc import RTCConfig
    from rapac_rl.methods import load_actor
    from rapac_rl.policies import read_checkpoint
    from rapac_rl.policies.generator_actor import check_noise_scale
    from rapac_rl.profiles import profile
    from rapac_rl.remote import PolicyServer, actor_metadata

    torch.set_num_threads(args.threads)
    with one_line_errors():
        task = read_checkpoint(args.checkpoint)["task"]
    noise_scale = profile(task).noise_scale if args.noise_scale is None else args.noise_scale
    try:
        check_noise_scale(noise_scale)
    except ValueError as error:
        raise fail(f"--noise-scale: {error}") from None
    rtc = None
    if args.rtc is not None:
        rtc = RTCConfig(execute=profile(task).execute if args.execute is None else args.execute, mask=args.rtc)
    with one_line_errors():
        actor = load_actor(args.checkpoint, rtc=rtc, generator=torch.Generator().manual_seed(args.seed),
                           noise_scale=noise_scale)
    server = PolicyServer(actor, actor_metadata(actor, task=task, seed=args.seed), host=args.host, port=args.port,
                          max_request_bytes=args.max_request_bytes)
    meta = server.metadata
    server.serve_forever(f"serving {meta['method']} ({args.checkpoint}, {task}, alignment {meta['alignment']}, "
                         f"H={meta['horizon']}) on ws://{args.host}:{args.port}; Ctrl-C stops")
    return 0


if __name__ == "__main__":
    sys.exit(main())
