"""``bench``: timing the planner (end to end, variants, peers, optimality, scaling)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from ocp.cli.common import DEFAULT_OUT, EXIT_FAILED, EXIT_OK, add_executor, ints, positive, progress
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    bench = sub.add_parser("bench", help="time the planner on the built-in scenarios")
    bench.add_argument("--scenarios", nargs="+", help="scenario names (default: planar3-flip, planar3-flip-limited "
                                                     "and spatial4-flip; the planar3 ones with --peers; the "
                                                     "optimality set with --optimality)")
    bench.add_argument("--repeat", type=int, default=1, help="runs per scenario; the median is reported")
    bench.add_argument("--out", type=Path, help="markdown table (default out/bench.md; out/peers.md with --peers, "
                                                "out/variants.md with --variants; the committed tables: --out "
                                                "results/NAME.md)")
    add_executor(bench, "the scenario runs", note="; runs sharing a machine slow each other down")
    bench.add_argument("--solve-args", default="", metavar="'ARGS'",
                       help="extra reorient solve arguments for every run, e.g. '--starts 4 --jobs 2'")
    bench.add_argument("--variants", action="store_true",
                       help="instead: solve one fixed mesh with each derivative mode and IPOPT option set, side by "
                            "side (scenarios default planar3-flip spatial4-flip)")
    bench.add_argument("--peers", action="store_true",
                       help="solve the planar3 scenarios with rockit too (same discretisation and start) and compare")
    bench.add_argument("--nodes", type=ints, metavar="N[,N2...]",
                       help="mesh intervals: with --variants the first (default 80); with --peers all (default: the "
                            "coarse and refined meshes reorient solve uses from the warm start, up to 400)")
    bench.add_argument("--optimality", action="store_true",
                       help="instead: per scenario the default and multi-start plans against the gait estimate and "
                            "the certified bound; writes optimality.md and optimality.png (default into out/)")
    bench.add_argument("--starts", type=int, default=8, metavar="K", help="with --optimality: multi-start starts "
                                                                          "(default 8)")
    bench.add_argument("--scaling", action="store_true",
                       help="scaling study instead: solve time against the mesh intervals (one scenario, the same warm "
                            "start, one IPOPT run per N; --scenarios S picks it, default planar3-flip) and against the "
                            "number of links (seeded random 3D chains, 90 deg about x, default solve); writes "
                            "scaling.csv, scaling.md and scaling.png and prints the fitted log-log slopes. Exit code 1 "
                            "if a point failed (IPOPT did not converge on an N; a chain's plan did not verify); the "
                            "timing targets are reported, never an exit code")
    bench.add_argument("--intervals", type=int, nargs="*", metavar="N",
                       help="with --scaling: mesh intervals, each >= 2 (default 25 50 100 200 400 800; none: skip)")
    bench.add_argument("--links", type=int, nargs="*", metavar="L",
                       help="with --scaling: numbers of links, each >= 3 (default 3 4 5 6 7 8 9 10; none: skip)")
    bench.add_argument("--seed", type=int, help="with --scaling: seed of the random chains (default 0)")
    bench.add_argument("--out-dir", type=Path, help="with --scaling or --optimality: output directory (default out)")
    bench.add_argument("--corpus", action="store_true", help="the robot corpus instead (ocp/tools/corpus.py): seeded "
                       "random chains and trees and public URDFs, seeded turns, each solved by reorient solve; writes "
                       "corpus.md and corpus.csv (into --out-dir, default out; --seed, --jobs, --scheduler apply)")
    bench.add_argument("--only", metavar="PATTERN", help="with --corpus: robots whose name matches (e.g. 'chain*,a1')")
    bench.add_argument("--quick", action="store_true", help="with --corpus: a smoke subset (3 chains, 1 tree, 90 deg)")
    bench.add_argument("--timeout", type=positive, metavar="S", help="with --corpus: seconds per run (default 900)")
    bench.add_argument("--work-dir", type=Path, help="with --corpus: keep every run's files and plan here")
    bench.set_defaults(handler=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    if args.corpus or args.only is not None or args.quick or args.timeout is not None or args.work_dir is not None:
        from ocp.tools.corpus import run_corpus_command
        return run_corpus_command(args, progress=progress)
    if args.optimality:
        from ocp.tools.optimality import optimality_table, run_optimality
        if args.starts < 1 or args.jobs < 1:
            raise InputError(f"--starts and --jobs must be >= 1 (got {args.starts}, {args.jobs})")
        out = args.out_dir if args.out_dir is not None else DEFAULT_OUT
        rows = run_optimality(args.scenarios, args.starts, args.jobs, out, progress=progress)
        print(optimality_table(rows))
        print(f"wrote {out}/: optimality.md, optimality.png")
        return EXIT_OK if all(r["default verified"] and r["multi-start verified"] for r in rows) else EXIT_FAILED
    if args.scaling or any(getattr(args, k) is not None for k in ("intervals", "links", "seed", "out_dir")):
        return _run_scaling(args)
    if args.variants:
        return _run_variants(args)
    if args.peers:
        from ocp.tools.peers import run_peers
        return run_peers(args.scenarios, args.repeat, args.nodes, args.out or DEFAULT_OUT / "peers.md", progress=progress)
    if args.nodes is not None:
        raise InputError("--nodes goes with --peers or --variants (reorient bench times whole solves, which pick "
                         "their own mesh)")
    from ocp.tools.bench import run_bench
    return run_bench(args.scenarios, args.repeat, args.out or DEFAULT_OUT / "bench.md", progress=progress,
                     jobs=args.jobs, scheduler=args.scheduler, solve_args=tuple(shlex.split(args.solve_args)))


def _run_variants(args: argparse.Namespace) -> int:
    from ocp.tools.bench import machine_description
    from ocp.tools.variants import run_variants, variants_table
    nodes = args.nodes[0] if args.nodes else 80
    if nodes < 2 or args.repeat < 1:
        raise InputError(f"--nodes must be >= 2 and --repeat >= 1 (got {nodes}, {args.repeat})")
    scenarios = args.scenarios or ["planar3-flip", "spatial4-flip"]
    rows = run_variants(scenarios, nodes, args.repeat, progress=progress)
    table = variants_table(rows)
    print(table)
    out = args.out or DEFAULT_OUT / "variants.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    command = f"reorient bench --variants --nodes {nodes} --repeat {args.repeat}"
    out.write_text(f"# Solver variants\n\nGenerated by `{command}` on a {machine_description()}: the same mesh and "
                   "warm start for every row, variants run round-robin, medians. *evaluations*: IPOPT's time in our "
                   "functions; *IPOPT internal*: the rest (mostly the linear solver).\n\n" + table, encoding="utf-8")
    return 0 if all(r["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for r in rows) else 1


def _run_scaling(args: argparse.Namespace) -> int:
    """``reorient bench --scaling``: see :mod:`ocp.tools.scaling`."""
    from ocp.tools.scaling import ScalingConfig, run_scaling, scaling_report, write_scaling

    if not args.scaling:
        given = [f"--{k.replace('_', '-')}" for k in ("intervals", "links", "seed", "out_dir") if getattr(args, k) is not None]
        raise InputError(f"{', '.join(given)} needs --scaling")
    if args.repeat != 1:
        raise InputError("--repeat does not apply to --scaling (each point is one run)")
    if args.scenarios is not None and len(args.scenarios) != 1:
        raise InputError(f"--scaling takes one scenario for its intervals sweep (got {len(args.scenarios)})")
    out = args.out_dir if args.out_dir is not None else DEFAULT_OUT
    if out.exists() and not out.is_dir():
        raise InputError(f"--out-dir {out} exists and is not a directory; choose another --out-dir")
    changes: dict = {}
    for key in ("intervals", "links"):
        if getattr(args, key) is not None:
            changes[key] = tuple(getattr(args, key))
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.scenarios is not None:
        changes["scenario"] = args.scenarios[0]
    try:
        config = ScalingConfig(**changes)
    except InputError as exc:  # name the option, not the dataclass field
        raise InputError(exc.detail, field=f"--{(exc.field or 'scaling').replace('_', '-')}") from None
    command = "reorient bench --scaling"
    if args.scenarios is not None:
        command += f" --scenarios {config.scenario}"
    for key in ("intervals", "links"):
        if key in changes:
            command += f" --{key}" + "".join(f" {v}" for v in getattr(config, key))
    if args.seed is not None:
        command += f" --seed {config.seed}"
    if args.out_dir is not None:
        command += f" --out-dir {out}"
    study = run_scaling(config, progress=progress)
    files = write_scaling(study, out, command)
    print(scaling_report(study))
    print(f"wrote {out}/: " + ", ".join(f.name for f in files) + f" ({study.elapsed_s:.0f} s)")
    return EXIT_FAILED if study.failures else EXIT_OK

