"""Run a set of test files again and again in a checkout and tally the outcomes (issue 23's crash bar).

Each run is a fresh `python -X faulthandler -m pytest` process started in `--repo` (so that checkout's
packages import), one after the other. Every run's exit code, duration and pytest summary line is
appended to `--log` as it ends; a run killed by a signal (exit -11 is SIGSEGV) keeps its whole output,
faulthandler's stack included, in `--log`'s folder. Printed: one line per run and the tally.

    python -m bench.repeat_tests --repo /tmp/rel-clone --runs 30 [--log runs.jsonl] [TEST_FILE ...]

Without test files, the dynamic stage's own test files (`DYNAMIC_TESTS`) run; `--all` runs the suite.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

#: The test files of planner_core/dynamic (the whole-body OCP, its options, the Riccati sweep, the
#: compiled stack and the region boxes).
DYNAMIC_TESTS = ("tests/test_dynamic.py", "tests/test_dynamic_options.py", "tests/test_riccati.py",
                 "tests/test_stack.py", "tests/test_region_boxes.py")
SUMMARY = re.compile(r"^(?:=+ )?(\d+ (?:passed|failed|error).*?) in [\d.]+s", re.MULTILINE)


def verdict(code: int) -> str:
    """'passed', 'failed' (pytest's own non-zero codes) or the signal that ended the run."""
    if code == 0:
        return "passed"
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return "failed" if code in (1, 2, 3, 4, 5) else f"exit {code}"


def one_run(repo: Path, tests: list[str], log_dir: Path, index: int) -> dict:
    """Run pytest once in `repo`; the row logged for it (the output is kept when the run did not pass)."""
    started = time.perf_counter()
    process = subprocess.run([sys.executable, "-X", "faulthandler", "-m", "pytest", "-q", "-p", "no:cacheprovider",
                              *tests], cwd=repo, capture_output=True, text=True, env=dict(os.environ))
    output = process.stdout + process.stderr
    found = SUMMARY.findall(output)
    row = {"run": index, "exit": process.returncode, "verdict": verdict(process.returncode),
           "seconds": round(time.perf_counter() - started, 1), "summary": found[-1] if found else ""}
    if process.returncode != 0:
        kept = log_dir / f"run{index:03d}.out"
        kept.write_text(output)
        row["output"] = str(kept)
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tests", nargs="*", help="test files (default: the dynamic stage's)")
    parser.add_argument("--repo", type=Path, required=True, help="the checkout to run in (a fresh clone)")
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--all", action="store_true", help="run the whole suite")
    parser.add_argument("--log", type=Path, default=Path("repeat_tests.jsonl"))
    args = parser.parse_args()
    tests = [] if args.all else (args.tests or list(DYNAMIC_TESTS))
    args.log.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for index in range(1, args.runs + 1):
        row = one_run(args.repo.resolve(), tests, args.log.parent, index)
        rows.append(row)
        with args.log.open("a") as log:
            log.write(json.dumps(row) + "\n")
        print(f"run {index:2d}: {row['verdict']:<18} {row['seconds']:7.1f} s  {row['summary']}", flush=True)
    tally = Counter(row["verdict"] for row in rows)
    print(f"{len(rows)} runs of {' '.join(tests) or 'the whole suite'} in {args.repo}: "
          + ", ".join(f"{n} {what}" for what, n in tally.most_common()))
    return 0 if tally["passed"] == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
