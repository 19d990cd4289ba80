"""Remove the checkpoints of complete runs from the record (their results are kept).

``python reproduction/tidy.py [--dry-run]``: a run whose results file says "complete" needs
no checkpoint to continue, and a later ``ipsdem paper X -o reproduction/X`` skips it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ipsdem.io.results import ResultsError, read_results

HERE = Path(__file__).resolve().parent


def finished_checkpoints(root: Path) -> list[Path]:
    out = []
    for ck in sorted(root.glob("*/*.checkpoint.h5")):
        results = ck.with_name(ck.name.replace(".checkpoint.h5", ".h5"))
        try:
            if results.exists() and read_results(results).status == "complete":
                out.append(ck)
        except (OSError, ResultsError):
            continue  # an unreadable results file: its checkpoint may be all there is
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true")
    args = ap.parse_args()
    for ck in finished_checkpoints(HERE):
        print(("would remove " if args.dry_run else "removed ") + str(ck.relative_to(HERE)))
        if not args.dry_run:
            ck.unlink()


if __name__ == "__main__":
    main()
