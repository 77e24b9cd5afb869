"""fatigue-opt: the command line, a thin layer over fatigue_opt.api, fatigue_opt.studies.reproduce, fatigue_opt.certify,
fatigue_opt.report.pdf and gui."""
from __future__ import annotations

import os

# The dense algebra of a solve is small (collocation systems of a few states): OpenBLAS threads
# only add contention, 15 % more CPU for `solve j1` on 2 cores. Read when numpy loads, so first.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
from pathlib import Path

from fatigue_opt.progress import Monitor, sigint_cancels

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _say(text: str):
    print(text, flush=True)


def _fmus(args) -> Path:
    from fatigue_opt.api import ensure_fmus

    return ensure_fmus(args.fmu_dir, progress=_say)


def cmd_build(args) -> int:
    from fatigue_opt.build.build import build_package

    from fatigue_opt import paths

    out = args.out or paths.fmu_dir()
    build_package(paths.MODELICA, out, progress=_say, force=args.force)
    if args.ssp:
        from fatigue_opt.build.ssp import write_all

        for path in write_all(out, out / "ssp"):
            _say(f"wrote {path}")
    return EXIT_OK


def check_destinations(out: Path | None = None, reports=()):
    """Before any work: DestinationError unless the output directory and the report files can
    be written, so that no solve is lost to a destination found bad afterwards."""
    from fatigue_opt.results import check_directory, check_file

    if out is not None:
        check_directory(out, f"--out {out}")
    for report in reports:
        if report is not None:
            check_file(report, f"--report {report}")


def check_writable(path: Path):
    """Before checking a result file: DestinationError unless the certificate can be added to it."""
    from fatigue_opt.results import DestinationError, check_file

    try:
        check_file(path, str(path))
    except DestinationError as exc:
        raise DestinationError(f"{exc}: cannot add the certificate (--no-write checks without writing)") from None


def cmd_solve(args) -> int:
    from fatigue_opt.api import run
    from fatigue_opt.problems import load_problem

    problem = load_problem(args.problem)
    check_destinations(args.out, [args.report])
    fmu_dir = _fmus(args)
    monitor = Monitor(report=_say)
    from fatigue_opt.certify import CertificateError  # run certifies: it imports fatigue_opt.certify anyway

    with sigint_cancels(monitor):
        try:
            result = run(problem, fmu_dir, out=args.out, monitor=monitor,
                         command=" ".join(["fatigue-opt", *sys.argv[1:]]))
        except CertificateError as exc:  # a limit of the check, not of the input: exit 1, one line
            print(f"error: the solve finished, but its certificate could not be computed, so nothing was "
                  f"written: {exc}", file=sys.stderr)
            return EXIT_FAILED
    _say(f"{problem.name}: {result.status}: {result.message}")
    _say(f"objective J = {result.objective:.10g}; result in {result.path}")
    if result.verdict:
        _say(f"necessary conditions: {result.verdict}")
    if args.report:
        result.write_report(args.report)
        _say(f"report written to {args.report}")
    if result.status == "cancelled":
        return EXIT_INTERRUPTED
    return EXIT_OK if result.status in ("converged", "evaluated", "unbounded") else EXIT_FAILED


def cmd_check(args) -> int:
    from fatigue_opt.api import ensure_fmus
    from fatigue_opt.certify import certify_file, format_certificate

    try:
        if not args.no_write:
            check_writable(args.result)
        # the project's own FMUs, matched by SHA-256; never the file the result names
        fmu_dir = ensure_fmus(args.check_fmu_dir or args.fmu_dir, progress=_say)
        certificate = certify_file(args.result, write=not args.no_write, fmu_dir=fmu_dir)
    except ValueError as exc:  # ResultError, CertificateError, DestinationError: a broken file or place
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _say(format_certificate(certificate))
    return EXIT_OK if certificate["verdict"] == "holds" else EXIT_FAILED


def cmd_reproduce(args) -> int:
    from fatigue_opt.studies.reproduce import reproduce_bakir, reproduce_thesis

    if args.which == "models":
        return cmd_reproduce_models(args)
    check_destinations(args.out, [args.report])
    fmu_dir = _fmus(args)
    monitor = Monitor(report=_say, every=2.0)
    run = reproduce_thesis if args.which == "thesis" else reproduce_bakir
    with sigint_cancels(monitor):
        rep = run(args.out, fmu_dir, monitor)
    for title, table in rep.tables.items():
        if title != "findings":
            _say(f"\n{title}\n{table}")
    if rep.tables.get("findings"):
        _say("Findings:\n" + rep.tables["findings"])
    if not rep.written:
        _say(f"\ninterrupted: {args.out} keeps its earlier reproduction (more complete than this one); "
             f"nothing of this run was written")
        return EXIT_INTERRUPTED
    _say(f"\nresults in {args.out}; summary in {Path(args.out) / (rep.name + '_summary.md')}")
    if args.report and rep.results:
        from fatigue_opt.report.pdf import write_reproduction_report

        write_reproduction_report(rep, args.report)
        _say(f"report written to {args.report}")
    return EXIT_OK if rep.complete else EXIT_INTERRUPTED


def cmd_reproduce_models(args) -> int:
    """The continuous-input models' published results (fatigue_opt.studies.models): simulations only."""
    from fatigue_opt.studies.models import reproduce_models

    check_destinations(args.out, [args.report])
    rep = reproduce_models(args.out, _fmus(args), Monitor(report=_say))
    for title, table in rep.tables.items():
        if title != "findings":
            _say(f"\n{title}\n{table}")
    _say("Findings:\n" + "\n".join(f"- {f}" for f in rep.findings))
    _say(f"\nresults in {args.out}; summary in {Path(args.out) / 'models_summary.md'}")
    if args.report:
        from fatigue_opt.report.models import write_models_report

        write_models_report(rep, args.report)
        _say(f"report written to {args.report}")
    return EXIT_OK


def cmd_demo(args) -> int:
    out = Path(args.out)
    for which in ("thesis", "bakir"):
        check_destinations(out / which, [out / f"{which}_report.pdf"])
    status = EXIT_OK
    for which in ("thesis", "bakir"):
        ns = argparse.Namespace(which=which, out=out / which, report=out / f"{which}_report.pdf",
                                fmu_dir=args.fmu_dir)
        status = max(status, cmd_reproduce(ns))
        if status == EXIT_INTERRUPTED:
            break
    return status


def cmd_sweep(args) -> int:
    from fatigue_opt.sweep.run import run_study
    from fatigue_opt.sweep.study import load_study

    study = load_study(args.study)
    check_destinations(args.out)
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        print(f"error: --workers: expected a positive number of workers for the LocalCluster, got {args.workers}"
              + (" with --scheduler (whose cluster has its own workers)" if args.scheduler else ""), file=sys.stderr)
        return EXIT_BAD_INPUT
    fmu_dir = _fmus(args)
    run = run_study(study, args.out, fmu_dir, scheduler=args.scheduler, workers=args.workers, say=_say)
    for index, error in run.failures[:10]:
        _say(f"point {index} failed: {error}")
    _say(f"{study.name}: {run.done} solved, {run.failed} failed, {run.skipped} done before; "
         f"table in {Path(args.out) / 'table.parquet'} and table.csv")
    if run.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if run.failed == 0 else EXIT_FAILED


def cmd_report(args) -> int:
    from fatigue_opt.results import ResultError
    from fatigue_opt.sweep.report import write_study_report

    check_destinations(reports=[args.pdf])
    try:
        write_study_report(args.directory, args.pdf, _fmus(args), say=_say)
    except ResultError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _say(f"report written to {args.pdf}")
    return EXIT_OK


def cmd_gui(args) -> int:
    from fatigue_opt.gui.app import main as gui_main

    return gui_main(args)


def cmd_session(args) -> int:
    from fatigue_opt.report.session import write_session_report
    from fatigue_opt.session_problem import load_session
    from fatigue_opt.solvers.session import solve_session_to

    problem = load_session(args.problem)
    check_destinations(args.out, [args.report])
    monitor = Monitor(report=_say, every=0.0)  # a line per train (the trains take about a second each)
    with sigint_cancels(monitor):
        data = solve_session_to(problem, args.out, args.fmu_dir, monitor, say=_say, certify=args.certify)
    if args.report is not None:
        write_session_report(data, args.report)
        _say(f"report {args.report}")
    s = data["summary"]
    _say(f"{s.get('trains', 0)}/{problem.trains} trains done, {s.get('trains_met', 0)} meet the task; "
         f"{args.out / 'session.json'}")
    return EXIT_INTERRUPTED if data["status"] == "cancelled" else EXIT_OK


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fatigue-opt", description="Optimal strategies of muscle force under fatigue.")
    p.add_argument("--fmu-dir", type=Path, default=None, help="where the FMUs are built (default build/fmus)")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build all FMUs from the Modelica sources into build/fmus")
    b.add_argument("--out", type=Path, default=None)
    b.add_argument("--force", action="store_true", help="rebuild even if nothing changed")
    b.add_argument("--ssp", action="store_true",
                   help="also write the coupled systems (SSP 1.0: stimulator + muscle, controller + muscle) into OUT/ssp")
    b.set_defaults(handler=cmd_build)
    s = sub.add_parser("solve", help="solve a problem file")
    s.add_argument("problem", type=Path)
    s.add_argument("--out", type=Path, required=True, help="directory for result.json and trajectory.csv")
    s.add_argument("--report", type=Path, default=None, help="also write a PDF report")
    s.set_defaults(handler=cmd_solve)
    c = sub.add_parser("check", help="check a result file: feasible, reproduced, necessary conditions of optimality")
    c.add_argument("result", type=Path)
    c.add_argument("--no-write", action="store_true", help="do not add the certificate to the result file")
    c.add_argument("--fmu-dir", dest="check_fmu_dir", type=Path, default=None, metavar="DIR",
                   help="the project's FMUs to match the result's SHA-256 against (default build/fmus)")
    c.set_defaults(handler=cmd_check)
    r = sub.add_parser("reproduce", help="reproduce the tables of a seed document")
    r.add_argument("which", choices=["thesis", "bakir", "models"],
                   help="thesis, bakir, or models (the published results of the continuous-input models)")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--report", type=Path, default=None)
    r.set_defaults(handler=cmd_reproduce)
    e = sub.add_parser("session", help="a stimulation session: receding horizon over trains, with baselines")
    e.add_argument("problem", type=Path)
    e.add_argument("--out", type=Path, required=True, help="directory for session.json (a rerun continues it)")
    e.add_argument("--report", type=Path, default=None, help="also write a PDF report")
    e.add_argument("--certify", action="store_true", help="certify each train chosen by a one-train window")
    e.set_defaults(handler=cmd_session)
    d = sub.add_parser("demo", help="build, reproduce both seed documents and write their reports")
    d.add_argument("--out", type=Path, default=Path("out/demo"))
    d.set_defaults(handler=cmd_demo)
    w = sub.add_parser("sweep", help="solve every point of a study file (a sweep, sample or population) on Dask")
    w.add_argument("study", type=Path)
    w.add_argument("--out", type=Path, required=True, help="directory for the table and each point's result")
    w.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://HOST:8786); default: a LocalCluster on this machine")
    w.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the LocalCluster (default: one per core)")
    w.set_defaults(handler=cmd_sweep)
    rp = sub.add_parser("report", help="write the PDF report of a study directory (fatigue-opt sweep --out)")
    rp.add_argument("directory", type=Path)
    rp.add_argument("--pdf", type=Path, required=True)
    rp.set_defaults(handler=cmd_report)
    g = sub.add_parser("gui", help="start the desktop tool")
    g.add_argument("problem", type=Path, nargs="?")
    g.add_argument("--run", action="store_true", help="solve the problem at start")
    g.add_argument("--screenshot", type=Path, default=None, help="save a picture of the window and exit")
    g.add_argument("--result", type=Path, default=None, help="open a result file")
    g.add_argument("--session", type=Path, default=None, metavar="DIR",
                   help="open a session directory (fatigue-opt session --out DIR)")
    g.set_defaults(handler=cmd_gui)
    return p


def main(argv=None) -> int:
    from fatigue_opt.build.errors import ModelError

    from fatigue_opt.fmu_driver import FmuError
    from fatigue_opt.problems import ProblemError
    from fatigue_opt.results import DestinationError

    args = parser().parse_args(argv)
    try:
        return args.handler(args)
    except (ProblemError, ModelError, DestinationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # e.g. a full disk while writing: the writers keep the earlier files
        print(f"error: {exc.filename}: {exc.strerror}" if exc.filename else f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except FmuError as exc:
        print(f"error: the FMU failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
