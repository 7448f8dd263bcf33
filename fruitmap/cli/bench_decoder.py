"""`fruitmap bench decoder`: cost of the decoder's hot path per architecture, and its accuracy.

For each architecture (`--arch WIDTHxLAYERS[sK]`, untrained weights: the cost does not depend on
them) and each trained prior (`--prior FILE`), times SDF + dSDF/dpoint + dSDF/dlatent of 20k
object-frame points for one latent with `--threads` torch threads: the fused path
(`SdfDecoder.sdf_and_jacobians`) and, for comparison, autograd through `forward()` with a
per-point latent. Reports the median over `--repeats` runs in microseconds per point. For a
trained prior it also fits `--eval-count` held-out shapes (`fruitmap prior eval`) for accuracy.
Writes OUT/decoder.json and OUT/decoder.md.
"""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

from fruitmap.cli.bench import add_bench_parser
from fruitmap.errors import InvalidArgumentError

DEFAULT_ARCHS = ["4x64", "4x96", "3x128", "4x128", "4x128s2", "5x128", "3x256", "8x512s4"]


SUMMARY = "decoder forward + Jacobians, microseconds per point, per architecture"


def register(subparsers) -> None:
    parser = add_bench_parser(subparsers, "decoder", SUMMARY, __doc__)
    parser.add_argument("--arch", action="append", help=f"repeatable; default {DEFAULT_ARCHS}")
    parser.add_argument("--prior", action="append", default=[], help="trained prior file/name")
    parser.add_argument("--points", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--eval-count", type=int, default=0, help="held-out fits per prior")
    parser.add_argument("--out", default="bench_out/decoder")
    parser.set_defaults(func=run)


def parse_arch(text: str) -> dict:
    """'4x128' -> 4 hidden layers of 128; '4x128s2' adds the skip connection at layer 2."""
    match = re.fullmatch(r"(\d+)x(\d+)(?:s(\d+))?", text)
    if not match:
        raise InvalidArgumentError(
            f"architecture {text!r} is not LAYERSxWIDTH[sSKIP], e.g. 4x128 or 4x128s2",
            reason="BAD_ARCHITECTURE",
        )
    layers, width, skip = match.groups()
    return {
        "hidden_layers": int(layers),
        "hidden_width": int(width),
        "skip_layer": None if skip is None else int(skip),
    }


def _median_us_per_point(fn, points: int, repeats: int) -> float:
    fn()  # warm-up: allocator, thread pool
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times) / points * 1e6


def time_decoder(decoder, points: int, repeats: int) -> dict:
    import torch

    generator = torch.Generator().manual_seed(0)
    x = (torch.rand(points, 3, generator=generator) * 2 - 1) * 0.6 * decoder.radius_bound_m
    z = torch.randn(decoder.latent_size, generator=generator) * 0.05

    def autograd() -> None:
        xa = x.clone().requires_grad_(True)
        za = z.expand(points, -1).clone().requires_grad_(True)
        decoder(xa, za).sum().backward()

    return {
        "parameters": decoder.parameter_count(),
        "fused_us_per_point": _median_us_per_point(
            lambda: decoder.sdf_and_jacobians(x, z), points, repeats
        ),
        "autograd_us_per_point": _median_us_per_point(autograd, points, max(3, repeats // 3)),
        "sdf_only_us_per_point": _median_us_per_point(lambda: decoder.sdf(x, z), points, repeats),
    }


def _name(arch: dict) -> str:
    skip = "" if arch["skip_layer"] is None else f"s{arch['skip_layer']}"
    return f"{arch['hidden_layers']}x{arch['hidden_width']}{skip}"


def run(args) -> int:
    import torch

    from fruitmap.priors.decoder import SdfDecoder
    from fruitmap.priors.evaluate import evaluate_held_out
    from fruitmap.priors.prior import load_prior

    torch.set_num_threads(args.threads)
    rows = []
    for text in args.arch or ([] if args.prior else DEFAULT_ARCHS):
        arch = parse_arch(text)
        decoder = SdfDecoder(latent_size=32, **arch).eval()
        for parameter in decoder.parameters():
            parameter.requires_grad_(False)
        rows.append({"decoder": _name(arch), **time_decoder(decoder, args.points, args.repeats)})
        print(json.dumps(rows[-1]), flush=True)
    for name in args.prior:
        prior = load_prior(name)
        row = {
            "decoder": f"{_name(prior.architecture)} ({name})",
            **time_decoder(prior.decoder, args.points, args.repeats),
        }
        if args.eval_count > 0:
            result = evaluate_held_out(prior, args.eval_count)
            row["eval"] = {"count": result["count"], "seeds": result["seeds"], **result["mean"]}
        rows.append(row)
        print(json.dumps(rows[-1]), flush=True)

    # The load average says how much other work shared the CPUs while this ran.
    load = os.getloadavg()[0]
    machine = (
        f"{platform.machine()}, {os.cpu_count()} CPUs visible, {args.threads} torch threads, "
        f"1-min load average {load:.1f} at the end"
    )
    report = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": machine,
        "torch": torch.__version__,
        "points": args.points,
        "repeats": args.repeats,
        "rows": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "decoder.json").write_text(json.dumps(report, indent=2))
    lines = [
        f"Decoder cost, {args.points} points, one latent, median of {args.repeats} runs, {machine}",
        "",
        "| decoder | parameters | fused SDF+Jacobians (µs/pt) | autograd (µs/pt) | "
        "SDF only (µs/pt) | held-out chamfer (mm) | F-score@5mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        ev = row.get("eval")
        accuracy = (
            f"{ev['chamfer_mm']:.3f} ({ev['count']} shapes) | {100 * ev['fscore']:.2f} %"
            if ev
            else "- | -"
        )
        timing = (
            f"{row['fused_us_per_point']:.2f} | {row['autograd_us_per_point']:.2f} | "
            f"{row['sdf_only_us_per_point']:.2f}"
        )
        lines.append(f"| {row['decoder']} | {row['parameters']} | {timing} | {accuracy} |")
    (out / "decoder.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
