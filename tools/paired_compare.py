"""Compare a campaign's two arms trial by trial (the same trials run two ways).

    python tools/paired_compare.py REPORT.json[.gz] --key contact_model --a fast --b detailed \\
        --metric force_min_N --metric force_max_N [--relative insertion_time_s] [--confidence 0.95]

REPORT is a ``forceskills campaign`` report (gzipped or not) whose grid has the key with both
values and common seeding (the default), so that each trial of one arm has a partner in the
other: the same parameters and seed. Prints, per metric, the paired difference's mean with its
Student-t interval, its spread and largest magnitude, and each arm's min and max with the
differences of the extremes (``forceskills.analysis.campaign.paired``).
Exit 0, or 2 with one line on bad input.
"""

from __future__ import annotations

import argparse
import sys

from forceskills.analysis.campaign.paired import compare_arms, format_comparison
from forceskills.analysis.campaign.report import load_report
from forceskills.errors import ConfigError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report")
    ap.add_argument("--key", required=True, help="the grid key whose two values are the arms")
    ap.add_argument("--a", required=True, help="arm a (the differences are a - b)")
    ap.add_argument("--b", required=True, help="arm b")
    ap.add_argument("--metric", action="append", default=[], help="a metric compared as a - b")
    ap.add_argument("--relative", action="append", default=[], help="a metric compared as (a - b) / b")
    ap.add_argument("--confidence", type=float, default=0.95)
    args = ap.parse_args(argv)
    try:
        if not 0.0 < args.confidence < 1.0:
            raise ConfigError(f"--confidence must be in (0, 1), got {args.confidence}")
        report = load_report(args.report, option="REPORT")
        c = compare_arms(report, args.key, args.a, args.b, args.metric, args.relative, confidence=args.confidence)
    except ConfigError as exc:
        print(f"paired_compare: {exc}", file=sys.stderr)
        return 2
    print(format_comparison(c))
    return 0


if __name__ == "__main__":
    sys.exit(main())
