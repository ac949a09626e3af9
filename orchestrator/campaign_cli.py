"""``python -m orchestrator campaign ...``: the campaign commands, a thin layer over
orchestrator.campaigns (docs/campaigns.md), and their sub-parser."""
from __future__ import annotations

import sys
from pathlib import Path

from . import extras
from .api import simulate
from .campaigns.design import DEFAULT_MAX_CASES
from .cli_args import positive_int, print_problems
from .errors import InvalidSystem
from .master.result import EXIT_FAILED, EXIT_INVALID


def add_parser(sub) -> None:
    """The ``campaign`` command and its sub-commands, under the master's sub-parsers ``sub``."""
    camp = sub.add_parser("campaign", help="parameter sweeps, designs of experiments, Monte Carlo (on Dask)")
    csub = camp.add_subparsers(dest="campaign_command", required=True)
    crun = csub.add_parser("run", help="run a campaign's cases on a LocalCluster or a Dask scheduler")
    crun.add_argument("file", help="campaign file (ssp/campaigns/*.json)")
    crun.add_argument("-o", "--output", required=True, metavar="DIR", help="results directory")
    where = crun.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, help="LocalCluster worker processes (default: the number of cores)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    crun.add_argument("--resume", action="store_true", help="run only the cases missing, changed or failed in DIR")
    crun.set_defaults(func=cmd_campaign_run)
    cval = csub.add_parser("validate", help="check the file, the system and every case's parameters")
    cval.add_argument("file", help="campaign file (ssp/campaigns/*.json)")
    for sp in (crun, cval):
        sp.add_argument("--max-cases", type=positive_int, default=DEFAULT_MAX_CASES, metavar="N",
                        help=f"refuse a design of more than N cases (default {DEFAULT_MAX_CASES:,})")
    cval.set_defaults(func=cmd_campaign_validate)
    cst = csub.add_parser("status", help="counts by status, time used and left, slowest and failed cases")
    cst.add_argument("dir", help="a campaign's results folder (the -o of campaign run)")
    cst.set_defaults(func=cmd_campaign_status)
    crep = csub.add_parser("report", help="DIR/report.md with tables and figures")
    crep.add_argument("dir", help="a campaign's results folder (the -o of campaign run)")
    crep.set_defaults(func=cmd_campaign_report)
    crer = csub.add_parser("rerun", help="one case again as a single run with the full MCAP log")
    crer.add_argument("dir", help="a campaign's results folder (the -o of campaign run)")
    crer.add_argument("case", help="the case's index or hash")
    crer.add_argument("-o", "--output", required=True, metavar="CASE.mcap", help="the log of the run to write")
    crer.set_defaults(func=cmd_campaign_rerun)


def cmd_campaign_validate(args) -> int:
    extras.campaigns(f"campaign {args.campaign_command}")
    from . import campaigns
    try:
        c = campaigns.load(args.file, max_cases=args.max_cases)
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    print(f"{args.file}: valid: {len(c.cases)} cases ({c.design['type']} design over "
          f"{', '.join(f.name for f in c.factors)}), {len(c.metrics)} metrics, every case checked against "
          f"{len(c.system.components)} FMUs")
    return 0


def cmd_campaign_run(args) -> int:
    extras.campaigns(f"campaign {args.campaign_command}")
    from . import campaigns
    try:
        c = campaigns.load(args.file, max_cases=args.max_cases)
        summary = campaigns.run(c, Path(args.output), workers=args.workers, scheduler=args.scheduler,
                                resume=args.resume, announce=lambda text: print(text, file=sys.stderr))
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    except campaigns.CampaignError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{c.name}: ran {summary['ran']} cases ({summary.get('ok', 0)} ok, {summary.get('fault', 0)} fault, "
          f"{summary.get('timeout', 0)} timeout, {summary.get('crashed', 0)} crashed) -> "
          f"{Path(args.output) / 'results.parquet'}")
    if summary.get("interrupted"):
        print("interrupted: the rows so far are on disk; run again with --resume", file=sys.stderr)
        return 130
    return 0


def _on_campaign_dir(args, describe) -> int:
    extras.campaigns(f"campaign {args.campaign_command}")
    """``describe(DIR)``'s text printed; a folder that holds no campaign is exit 2."""
    from .campaigns import CampaignError
    try:
        print(describe(Path(args.dir)))
    except (FileNotFoundError, CampaignError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    return 0


def cmd_campaign_status(args) -> int:
    from .campaigns import status
    return _on_campaign_dir(args, status)


def cmd_campaign_report(args) -> int:
    from .campaigns import report
    return _on_campaign_dir(args, lambda folder: f"wrote {report(folder)}")


def cmd_campaign_rerun(args) -> int:
    extras.campaigns(f"campaign {args.campaign_command}")
    from . import campaigns
    from .campaigns.metrics import compute, signals
    from .campaigns.report import load_dir
    try:
        record, _ = load_dir(Path(args.dir))
        c = campaigns.load(record["file"], check_cases=False)
    except (FileNotFoundError, InvalidSystem, campaigns.CampaignError) as err:
        if isinstance(err, InvalidSystem):
            print_problems(err.problems)
        else:
            print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    case = next((k for k in c.cases if str(k.index) == args.case or k.key == args.case), None)
    if case is None:
        print(f"error: no case {args.case!r} in {args.dir}: give its index (0..{len(c.cases) - 1}) or its hash",
              file=sys.stderr)
        return EXIT_INVALID
    from .campaigns.store import campaign_file_at
    own = campaign_file_at(Path(args.dir), Path(args.output))
    if own is not None:
        print(f"error: -o {args.output}: is the campaign's own {own} in {args.dir}, which the rerun would replace; "
              f"give another output file, e.g. case{case.index}.mcap", file=sys.stderr)
        return EXIT_INVALID
    try:
        from .master.observers import Recorder
        every_step = Recorder(signals(c.metrics), every=1)  # the metrics as the campaign computed them
        result = simulate(c.system_of(case).with_parameters(case.parameters), output=Path(args.output),
                          record=None, observers=[every_step], progress=True, handle_signals=True)
    except InvalidSystem as err:  # an output that is a folder, an input, a foreign file
        print_problems(err.problems)
        return EXIT_INVALID
    for name, value in compute(result, c.metrics).items():
        print(f"  {name} = {value:.6g}")
    print(f"case {case.index} ({case.key}): {'completed' if result.completed else 'failed: ' + result.reason}, "
          f"{result.steps} steps -> {args.output}")
    return 0 if result.completed else (result.exit_code or EXIT_FAILED)
