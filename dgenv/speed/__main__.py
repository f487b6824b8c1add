"""``python -m dgenv.speed --train [--task ENV] [--steps N] [--quick] [--json]``: the training speed
(:func:`dgenv.speed.training.train_bench`) without the ``dgenv`` command line."""

from __future__ import annotations

from .training import TRAIN_BUDGET, TRAIN_BUDGET_QUICK, TRAIN_TASK, train_bench


def main(argv=None) -> int:
    """``python -m dgenv.speed --train [--task ENV] [--steps N] [--quick] [--json]``: :func:`train_bench`."""
    import argparse
    import json
    import sys

    class _Parser(argparse.ArgumentParser):
        def error(self, message):
            self.exit(2, f"{self.prog}: error: {message}\n")

    p = _Parser(prog="python -m dgenv.speed", description="training speed: native batched PPO against SB3")
    p.add_argument("--train", action="store_true", required=True, help="run train_bench")
    p.add_argument("--task", default=TRAIN_TASK, help=f"task (default {TRAIN_TASK})")
    p.add_argument("--steps", type=int, help=f"agent-steps each (default {TRAIN_BUDGET}, --quick {TRAIN_BUDGET_QUICK})")
    p.add_argument("--quick", action="store_true", help="the smaller budget")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        res = train_bench(args.task, args.steps, quick=args.quick)
    except (ValueError, RuntimeError) as exc:
        print(f"python -m dgenv.speed: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=None if args.json else 2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
