"""Fuzz optarm's inputs: count what escapes as anything but an OptarmError.

The targets of ``tests/fuzzing.py`` (mutated problem, study and URDF files, ``ik.solve``, the
trajectory and simulation entry points), each example in a forked child so that a crash (a
signal) or a hang (the per-example timeout) is counted too, not the end of the run. Outcomes per
target: ``ok`` (a result, its properties held), ``OptarmError`` (refused clearly), ``escaped``
(any other exception: a traceback for the user), ``property`` (a result that broke a checked
property: a silent wrong answer), ``crash`` and ``hang``.

    python benchmarks/fuzz_inputs.py --examples 1000 [--targets "ik.solve" ...] [--out FILE]

Runs against whichever optarm is imported first: ``PYTHONPATH=<other checkout>`` measures
another version with the same inputs (the "before" of a change).
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import random
import signal
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from _common import machine  # noqa: E402
from fuzzing import TARGETS  # noqa: E402

import optarm  # noqa: E402
from optarm.errors import OptarmError  # noqa: E402


def run_one(target: str, seed: int, folder: Path) -> dict:
    """One example in this process: its outcome and, for an escape, where and what."""
    rng = random.Random(seed)

    def draw(options, label):
        return rng.choice(list(options))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            TARGETS[target](draw, folder)
        except OptarmError as error:
            return {"outcome": "OptarmError", "kind": type(error).__name__}
        except AssertionError:
            return {"outcome": "property", "kind": "AssertionError",
                    "where": traceback.format_exc().strip().splitlines()[-3][:160]}
        except BaseException as error:  # noqa: BLE001 - what escapes is what we count
            last = traceback.extract_tb(error.__traceback__)[-1]
            return {"outcome": "escaped", "kind": type(error).__name__,
                    "message": " ".join(str(error).split())[:160],
                    "where": f"{Path(last.filename).name}:{last.lineno}"}
    return {"outcome": "ok"}


def _child(connection, target: str, seed: int, folder: Path) -> None:
    try:
        report = run_one(target, seed, folder)
    except BaseException as error:  # noqa: BLE001
        report = {"outcome": "escaped", "kind": type(error).__name__}
    connection.send(report)


def run_forked(target: str, seed: int, folder: Path, timeout: float) -> dict:
    """`run_one` in a forked child; a signal death is a crash, a timeout a hang."""
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(send, target, seed, folder))
    child.start()
    send.close()
    report = None
    if receive.poll(timeout):
        try:
            report = receive.recv()
        except EOFError:   # the child died without a report: a crash
            pass
    child.join(1.0 if report is not None else 0.0)
    if child.is_alive():
        child.kill()
        child.join()
        if report is None:
            return {"outcome": "hang", "kind": f">{timeout:g} s"}
    if report is None:
        code = child.exitcode
        kind = signal.Signals(-code).name if code is not None and code < 0 else f"exit {code}"
        return {"outcome": "crash", "kind": kind}
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=200, help="examples per target")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per example")
    parser.add_argument("--targets", nargs="*", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--out", default=None, help="also write the Markdown report here")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="optarm_fuzz_"))
    for target in args.targets:   # warm: what loads once is loaded before the forks
        run_one(target, args.seed, folder)
    outcomes = ("ok", "OptarmError", "escaped", "property", "crash", "hang")
    lines = [f"# Fuzzed inputs (optarm {optarm.__version__} from "
             f"{Path(optarm.__file__).parent})", "", machine(), "",
             f"`python benchmarks/fuzz_inputs.py --examples {args.examples} --seed {args.seed}`",
             "", "| target | examples | " + " | ".join(outcomes) + " |",
             "|---|---|" + "---|" * len(outcomes)]
    details = []
    for target in args.targets:
        counts: collections.Counter = collections.Counter()
        kinds: collections.Counter = collections.Counter()
        start = time.perf_counter()
        for k in range(args.examples):
            report = run_forked(target, args.seed * 1_000_003 + k, folder, args.timeout)
            counts[report["outcome"]] += 1
            if report["outcome"] not in ("ok", "OptarmError"):
                kinds[(report["outcome"], report.get("kind", ""), report.get("where", ""),
                       report.get("message", ""))] += 1
        lines.append(f"| {target} | {args.examples} | "
                     + " | ".join(str(counts[o]) for o in outcomes) + " |")
        details += [f"- {target}: {n} × {o} {kind} at {where}: {message}"
                    for (o, kind, where, message), n in kinds.most_common(12)]
        print(f"{target}: {dict(counts)} in {time.perf_counter() - start:.0f} s",
              file=sys.stderr)
    if details:
        lines += ["", "What escaped (most frequent first):", "", *details]
    report = "\n".join(lines) + "\n"
    print(report)
    if args.out:
        Path(args.out).write_text(report)


if __name__ == "__main__":
    main()
