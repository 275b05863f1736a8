"""Print the LaCAM columns of a `dpcn eval --policy lacam --json FILE` result as a
Markdown table: SR, EL/LB, first-solution time (median, max), re-plans per instance."""

from __future__ import annotations

import json
import sys


def main(path: str) -> None:
    d = json.load(open(path))
    print("| setting | n | SR | EL | EL/LB | first solution s (median / max) | re-plans |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in d["settings"]:

        def f(k: str, fmt: str, s: dict = s) -> str:
            v = s.get(k)
            return "-" if v is None else format(v, fmt)

        print(
            f"| {s['setting']} | {s['instances']} | {f('sr', '.2f')} | {f('el', '.1f')} | "
            f"{f('el_over_lb', '.3f')} | {f('first_solution_s_median', '.4f')} / "
            f"{f('first_solution_s_max', '.3f')} | {f('replans_mean', '.2f')} |"
        )


if __name__ == "__main__":
    main(sys.argv[1])
