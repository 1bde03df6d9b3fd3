"""reathm-demo: the main job of ``make demo``: the full graph against the simulator, recorded
into ``<out>/bag``, reported into ``<out>/report``, headline figures printed.

Where ROS 2 is set up the graph runs over DDS, its nodes in the processes its layout gives
(reathm_bringup.graph). On a ROS-free set-up
(tools/ros_setup.py: none) the same experiment, from the same configuration files, runs
through the in-process co-simulation of the same cores (reathm_bringup.inprocess), recorded
into the same bag layout; the first line printed and summary.json's ``transport`` say so.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from reathm_bringup.graph import GraphLayout, load_graph
from reathm_bringup.report import headline, write_report
from reathm_common.params import ParameterError

TRANSPORTS = ("auto", "dds", "in-process")


def ros_available() -> bool:
    """rclpy can be imported here (a system Jazzy or the wheels): the DDS graph can run."""
    return importlib.util.find_spec("rclpy") is not None


def _run_dds(layout: GraphLayout, out: Path, domain_id: int) -> int:
    from reathm_bringup.launch import run_graph
    print(f"reathm-demo: running graph '{layout.name}' over DDS ({len(layout.nodes)} nodes in "
          f"{len(layout.processes_for(None))} processes, ROS_DOMAIN_ID={domain_id}, loopback "
          f"only); process logs in {out / 'logs'}", flush=True)
    code = run_graph(layout, None, domain_id=domain_id, record=out / "bag",
                     log_dir=out / "logs", duration=None)
    if code != 0:
        print("reathm-demo: the graph did not finish cleanly; see the node logs", file=sys.stderr)
    return code


def _run_in_process(layout: GraphLayout, out: Path, why: str) -> int:
    from reathm_bringup.inprocess import IN_PROCESS_NODES, run_in_process
    node_kinds = {spec.executable for spec in layout.nodes}
    if not node_kinds <= IN_PROCESS_NODES:
        print(f"reathm-demo: graph '{layout.name}' has nodes the in-process loop does not stand "
              f"for ({', '.join(sorted(node_kinds - IN_PROCESS_NODES))}); it needs the DDS "
              f"graph (ROS 2 Jazzy)", file=sys.stderr)
        return 2
    print(f"reathm-demo: transport in-process, NO DDS graph ran ({why}): graph "
          f"'{layout.name}' through the in-process co-simulation of the same cores, recorded "
          f"into the same bag layout", flush=True)
    ran = run_in_process(layout.parameters(), out / "bag")
    print(f"reathm-demo: {ran['messages']} messages recorded; assumed transport delays "
          f"pipeline {ran['pipeline_delay'] * 1e3:.2f} ms, command "
          f"{ran['command_delay'] * 1e3:.2f} ms", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="reathm-demo", description=__doc__.splitlines()[0])
    parser.add_argument("graph", type=Path, help="graph layout file (config/graphs/*.yaml)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (replaced)")
    parser.add_argument("--domain-id", type=int,
                        default=int(os.environ.get("ROS_DOMAIN_ID", "42")))
    parser.add_argument("--transport", choices=TRANSPORTS, default="auto",
                        help="dds: the node graph; in-process: the co-simulation of the same "
                             "cores; auto (default): dds where ROS 2 is set up")
    parser.add_argument("--params-file", action="append", default=[], type=Path,
                        help="one more parameter file after the layout's own (repeatable), "
                             "e.g. a shorter experiment")
    args = parser.parse_args(argv)
    try:
        layout = load_graph(args.graph, args.params_file)
    except ParameterError as error:
        print(f"reathm-demo: configuration error: {error}", file=sys.stderr)
        return 2
    transport = args.transport
    if transport == "auto":
        transport = "dds" if ros_available() else "in-process"
    elif transport == "dds" and not ros_available():
        print("reathm-demo: --transport dds needs rclpy (ROS 2 Jazzy), which this set-up lacks",
              file=sys.stderr)
        return 2
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    try:
        if transport == "dds":
            code = _run_dds(layout, args.out, args.domain_id)
        else:
            why = ("asked for" if args.transport == "in-process"
                   else "ROS-free set-up: rclpy cannot be imported")
            code = _run_in_process(layout, args.out, why)
    except ParameterError as error:
        print(f"reathm-demo: configuration error: {error}", file=sys.stderr)
        return 2
    if code != 0:
        return code
    summary = write_report(args.out / "bag", args.out / "report")
    print("\n".join(["", f"ReaTHM demo '{layout.name}': headline figures"] +
                    [f"  {line}" for line in headline(summary)] +
                    [f"  bag: {args.out / 'bag'}", f"  report: {args.out / 'report'}"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
