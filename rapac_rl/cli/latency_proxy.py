"""``python -m rapac_rl.cli.latency_proxy``: a latency-injecting TCP proxy in front of a policy server
(:class:`~rapac_rl.remote.proxy.LatencyProxy`), netem's delay distributions where tc netem is not available."""

from __future__ import annotations

import sys

from rapac_rl.arguments import ArgumentParser
from rapac_rl.remote.proxy import DISTRIBUTIONS, Latency, LatencyProxy


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m rapac_rl.cli.latency_proxy", description=__doc__.split("\n\n")[0])
    parser.add_argument("--target", required=True, help="HOST:PORT of the policy server")
    parser.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: %(default)s)")
    parser.add_argument("--port", type=int, default=8100, help="port to listen on (default: %(default)s)")
    parser.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay in ms (default: %(default)s)")
    parser.add_argument("--jitter-ms", type=float, default=0.0, help="its spread in ms (default: %(default)s)")
    parser.add_argument("--distribution", choices=DISTRIBUTIONS, default="uniform",
                        help="how the jitter is spread (default: %(default)s; see Latency)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the delays (default: %(default)s)")
    args = parser.parse_args(argv)
    host, sep, port = args.target.rpartition(":")
    if not sep or not port.isdigit():
        raise SystemExit(f"error: --target must be HOST:PORT, got {args.target!r}")
    try:
        latency = Latency(args.delay_ms / 1000, args.jitter_ms / 1000, args.distribution)
    except ValueError as error:
        raise SystemExit(f"error: {error}") from None
    proxy = LatencyProxy(host, int(port), latency, host=args.host, port=args.port, seed=args.seed)
    proxy.serve_forever(f"proxy ws://{args.host}:{args.port} -> {args.target}, one-way {latency}; Ctrl-C stops")
    return 0


if __name__ == "__main__":
    sys.exit(main())
