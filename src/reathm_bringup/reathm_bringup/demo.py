"""reathm-demo: the main job of ``make demo``: the full graph against the simulator, recorded
into ``<out>/bag``, reported into ``<out>/report``, headline figures printed."""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from reathm_bringup.graph import load_graph
from reathm_bringup.launch import run_graph
from reathm_bringup.report import headline, write_report
from reathm_common.params import ParameterError


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="reathm-demo", description=__doc__.splitlines()[0])
    parser.add_argument("graph", type=Path, help="graph layout file (config/graphs/*.yaml)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (replaced)")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "42")))
    args = parser.parse_args(argv)
    try:
        layout = load_graph(args.graph)
    except ParameterError as error:
        print(f"reathm-demo: configuration error: {error}", file=sys.stderr)
        return 2
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    print(f"reathm-demo: running graph '{layout.name}' ({len(layout.nodes)} nodes, "
          f"ROS_DOMAIN_ID={args.domain_id}, loopback only); node logs in {args.out / 'logs'}",
          flush=True)
    code = run_graph(layout, None, domain_id=args.domain_id, record=args.out / "bag",
                     log_dir=args.out / "logs", duration=None)
    if code != 0:
        print("reathm-demo: the graph did not finish cleanly; see the node logs", file=sys.stderr)
        return code
    summary = write_report(args.out / "bag", args.out / "report")
    print("\n".join(["", f"ReaTHM demo '{layout.name}': headline figures"] +
                    [f"  {line}" for line in headline(summary)] +
                    [f"  bag: {args.out / 'bag'}", f"  report: {args.out / 'report'}"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
