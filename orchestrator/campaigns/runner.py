"""Running a campaign on Dask, the client's side: a LocalCluster by default, any Dask scheduler
when given one. The campaign's folder is store.py's, a case in a worker worker.py's.

The client makes every case (design.py), submits one task per case, and writes the rows as cases
finish: every ``FLUSH_ROWS`` rows or ``FLUSH_SECONDS`` seconds a Parquet part goes to
``DIR/parts/`` (written under a temporary name, then renamed: a ``kill -9`` loses at most the
rows not yet flushed). At the end the parts are folded into ``DIR/results.parquet``, the last row
of each case winning. ``--resume`` runs the cases whose content hash has no ``ok`` row yet.

A worker opens no path of the client's, so that any Dask cluster will do (Kubernetes, a cloud
service, a lab's machines; docs/campaigns.md): the system travels in each case's payload as data,
each FMU once per worker as bytes (``FmuStore``, a worker plugin: unpacked into the worker's own
folder under its sha256 and reused by every later case there), and a case's log comes back as
bytes in its row, for the client to write into ``DIR/logs``. Before any case runs, the client asks
every worker for the versions its results depend on (orchestrator/provenance.py: the project,
Python, fmpy and what the FMUs' builder names), and refuses a mismatch in one line naming the
worker and both versions.

In the worker (worker.py, ``run_case``) each case is one ``orchestrator.simulate`` of the system with the
case's parameters, recording only the signals the metrics read, no log unless asked; the checked
system is kept per worker process, so a case costs its FMUs' instantiation and its steps.
Faults are rows: an FMU error or a diverging state is ``fault`` with its reason; a run past the
time limit is ``timeout``; a worker process that dies inside a case (segfault, abort) makes Dask
retry the case on another worker, and after ``retries`` deaths the case is ``crashed``.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path


from .. import provenance
from . import metrics as metric_kinds
from .store import (CAMPAIGN_JSON, LOGS, PARTS, RESULTS, STATUSES, SUPERSEDED, CampaignError, _all_rows, _land_log,
                    _OutputLock, _Writer, fold, read_record)
from .worker import run_case

EXIT_WORKER_REIMPORT = 3  # a worker process that imported a script calling campaigns.run


def _row_base(campaign, case, run: int) -> dict:
    row = {"case": case.key, "index": case.index}
    for name, value in case.factors.items():
        row[name] = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    for target, value in case.parameters.items():
        row[target] = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    row["run"] = run
    return row


def run(campaign, out_dir: Path, workers: int | None = None, scheduler: str | None = None,
        resume: bool = False, progress: bool | None = None, announce=print) -> dict:
    """Run the campaign's missing cases; returns counts by status. Ctrl-C stops cleanly; the output
    folder is checked first and locked while the campaign runs."""
    import multiprocessing
    if multiprocessing.current_process().name.startswith("Dask Worker process"):
        # a worker process importing the caller's script again: its campaign must not start here.
        # One line, and the process ends; the client then says the workers did not start.
        sys.stderr.write("campaigns.run called while a Dask worker process imports the script: put the "
                         "campaign under `if __name__ == \"__main__\":` (docs/campaigns.md)\n")
        sys.stderr.flush()
        os._exit(EXIT_WORKER_REIMPORT)
    out_dir = Path(out_dir)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"workers = {workers!r}: valid is a whole number >= 1 (or None: one per core)")
    try:
        new_folder = not out_dir.exists()
    except (OSError, ValueError):
        new_folder = False  # _check_output says what is wrong with the path
    _check_output(campaign, out_dir, resume)
    try:
        with _OutputLock(out_dir):
            return _run(campaign, out_dir, workers, scheduler, progress, announce)
    except CampaignError:
        if new_folder and not any(p.name not in (LOGS,) for p in out_dir.iterdir()) \
                and not any((out_dir / LOGS).iterdir()):
            import shutil
            shutil.rmtree(out_dir, ignore_errors=True)  # nothing ran: leave no half-made folder
        raise


def _check_output(campaign, out_dir: Path, resume: bool) -> None:
    """Refuse an output folder that is not, or cannot become, this campaign's own."""
    shown = str(out_dir) if len(str(out_dir)) <= 200 else str(out_dir)[:197] + "..."
    record = out_dir / CAMPAIGN_JSON
    try:
        if Path(campaign.path).resolve() == record.resolve():
            raise CampaignError(f"{campaign.path} is the campaign file itself: {shown} keeps each run's record as "
                                f"{CAMPAIGN_JSON}; give another -o (or rename the campaign file)")
        if out_dir.is_symlink() and not out_dir.exists():
            raise CampaignError(f"{shown}: a symbolic link to nothing; give a folder")
        if out_dir.exists() and not out_dir.is_dir():
            raise CampaignError(f"{shown} is not a folder; give a folder for the results")
        if record.is_file():
            read_record(out_dir)  # a record of ours, or refused
            if not resume:
                raise CampaignError(f"{shown} already holds a campaign: add --resume to run its missing cases, "
                                    f"or give another -o")
        elif out_dir.is_dir() and ((out_dir / RESULTS).exists() or (out_dir / PARTS).exists()):
            raise CampaignError(f"{shown} holds {RESULTS} or {PARTS}/ but no {CAMPAIGN_JSON}: not a campaign folder "
                                f"of ours; give another -o")
        if (out_dir / LOGS).exists() and not (out_dir / LOGS).is_dir():
            raise CampaignError(f"{shown}/{LOGS} is a file; the campaign keeps its logs in that folder: give "
                                f"another -o")
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / LOGS).mkdir(exist_ok=True)
        probe = out_dir / f".write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except CampaignError:
        raise
    except (OSError, ValueError) as err:  # a path under a file, a name too long, /proc, read-only
        raise CampaignError(f"{shown}: cannot be the results folder ({err.strerror if isinstance(err, OSError) and err.strerror else err})") from None


def _local_cluster(workers, retries: int):
    """A LocalCluster of one-thread worker processes, and its client."""
    import logging
    import signal
    import threading
    import dask
    from distributed import Client, LocalCluster
    # allowed-failures: how many worker deaths a case may cause. worker-saturation 1.0: a worker
    # holds only the case it runs, so that a death counts against that case alone (Dask counts it
    # against every case queued on the dead worker).
    with dask.config.set({"distributed.scheduler.allowed-failures": retries,
                          "distributed.scheduler.worker-saturation": 1.0}):
        # The workers inherit SIGINT ignored: a Ctrl-C reaches the whole terminal group, and it is
        # the client that stops the campaign (and then the cluster), not each worker on its own.
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=":0", silence_logs=logging.ERROR)
        except Exception as err:
            raise CampaignError(
                f"the Dask workers did not start ({type(err).__name__}: {err}). Run from a script, a campaign "
                f"must be under `if __name__ == \"__main__\":`, since each worker process imports the script "
                f"again (docs/campaigns.md)") from None
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        return Client(cluster), cluster


def _connect(scheduler: str):
    from distributed import Client
    try:
        return Client(scheduler, timeout="10s"), None
    except Exception as err:  # OSError, TimeoutError, ValueError of an address that is none
        raise CampaignError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                            f"({type(err).__name__}: {str(err)[:120]}); valid is an address such as "
                            f"tcp://host:8786 of a running scheduler") from None


def _run(campaign, out_dir: Path, workers, scheduler, progress, announce) -> dict:
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    existing = _all_rows(out_dir)
    done = set(existing.loc[existing["status"] == "ok", "case"]) if len(existing) else set()
    keys = {c.key for c in campaign.cases}
    changed = int((~existing["case"].isin(keys)).sum()) if len(existing) else 0
    if changed:
        announce(f"{campaign.name}: {changed} rows of cases whose file, FMUs or parameters changed are "
                 f"superseded (kept in {SUPERSEDED})")
    run_number = int(existing["run"].max()) + 1 if len(existing) else 1
    todo = [c for c in campaign.cases if c.key not in done]
    client = cluster = None
    shipping_s = 0.0
    if todo:  # the workers before anything is written: a cluster that cannot start leaves nothing
        client, cluster = _connect(scheduler) if scheduler else _local_cluster(workers, campaign.retries)
        try:
            _check_workers(client)
            shipped = time.perf_counter()
            fmus = _ship_fmus(client, _systems_run(campaign))
            shipping_s = time.perf_counter() - shipped
        except BaseException:
            _close(client, cluster)
            raise
    record = {**campaign.resolved(), "versions": provenance.recorded_versions(), "case_keys": [c.key for c in campaign.cases],
              "runs": run_number, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    staged = out_dir / (CAMPAIGN_JSON + ".tmp")
    staged.write_text(json.dumps(record, indent=1, default=str))
    os.replace(staged, out_dir / CAMPAIGN_JSON)
    counts = {s: 0 for s in STATUSES}
    if not todo:
        fold(out_dir)
        announce(f"{campaign.name}: all {len(campaign.cases)} cases are done; nothing to run")
        return {"ran": 0, "cases": len(campaign.cases), **counts}

    import hashlib
    import pickle
    from dataclasses import replace
    system = campaign.system
    # each system the cases run as data, without what the client read from its files (the worker
    # reads its copies); its key, for the worker's cache, is its whole content (the file, the
    # overrides, the FMUs)
    by_variant = {}
    for variant, one in _systems_run(campaign).items():
        portable = replace(one, descriptions=None, checked=False, warnings=())
        own = {c.name: fmus[variant][c.name] for c in one.components}
        key = hashlib.sha256(pickle.dumps((portable, sorted(own.items())))).hexdigest()
        by_variant[variant] = {"system": portable, "system_key": key, "fmus": own}
    common = {"experiment": [system.start, system.stop, system.step, system.algorithm],
              "metrics": campaign.metrics, "signals": metric_kinds.signals(campaign.metrics),
              "keep_logs": campaign.keep_logs, "timeout_s": campaign.timeout_s}
    writer = _Writer(out_dir, run_number)
    bar = None
    interrupted, write_error = False, None
    try:
        announce(f"{campaign.name}: {len(todo)} of {len(campaign.cases)} cases to run on "
                 f"{len(client.scheduler_info()['workers'])} workers; dashboard {client.dashboard_link}")
        if progress is None:
            progress = sys.stderr.isatty()
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(todo), desc=campaign.name, unit="case", file=sys.stderr)
        by_key = {}
        futures = []
        started = time.monotonic()
        milestones = {max(1, round(len(todo) * k / 10)) for k in range(1, 11)}
        for case in todo:
            payload = {**common, **by_variant[case.variant],
                       "case": {"index": case.index, "key": case.key, "factors": case.factors,
                                "parameters": case.parameters}}
            future = client.submit(run_case, payload, key=f"case-{case.key}-run{run_number}", pure=False)
            by_key[future.key] = case
            futures.append(future)
        for future in as_completed(futures):
            case = by_key[future.key]
            row = _row_base(campaign, case, run_number)
            try:
                row.update(_land_log(future.result(), out_dir))
            except FutureCancelledError:
                continue
            except Exception as err:  # KilledWorker after `retries` deaths, or a bug in run_case
                killed = type(err).__name__ == "KilledWorker"
                row.update(status="crashed" if killed else "fault",
                           reason=(f"the worker process died in this case {campaign.retries + 1} times"
                                   if killed else f"{type(err).__name__}: {err}"))
            row["finished"] = time.time()
            counts[row["status"]] += 1
            try:
                writer.add(row)
            except CampaignError as err:
                write_error = err
                break
            done_now = sum(counts.values())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=sum(v for k, v in counts.items() if k != "ok"), refresh=False)
            elif done_now in milestones:  # off a terminal: a line at every tenth, for a log file or CI
                announce(f"{campaign.name}: {done_now} of {len(todo)} cases ({done_now - counts['ok']} not ok), "
                         f"{time.monotonic() - started:.0f} s")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        try:
            writer.flush()
        except CampaignError as err:
            write_error = write_error or err
        if bar is not None:
            bar.close()
        _close(client, cluster)
    if write_error is not None:
        raise write_error
    total = fold(out_dir)
    summary = {"ran": sum(counts.values()), "cases": len(campaign.cases), "rows": total,
               "interrupted": interrupted, "shipping_s": shipping_s, **counts}
    return summary


HEARTBEAT_AT_CLOSE = "Failed to communicate with scheduler during heartbeat"


class _HeartbeatAtClose:
    """Drops the one record a worker logs, with a traceback, when its heartbeat meets the scheduler
    already closed by our own shutdown (dask/distributed#7105, a race that loses nothing)."""

    def filter(self, record) -> bool:
        return not str(record.msg).startswith(HEARTBEAT_AT_CLOSE)


def _quiet_heartbeat_at_close() -> None:
    import logging
    worker_log = logging.getLogger("distributed.worker")
    if not any(isinstance(f, _HeartbeatAtClose) for f in worker_log.filters):
        worker_log.addFilter(_HeartbeatAtClose())


def _close(client, cluster) -> None:
    try:
        if cluster is not None:  # our own LocalCluster: its workers are about to lose the scheduler
            client.run(_quiet_heartbeat_at_close)
        client.close()
        if cluster is not None:
            cluster.close()
    except Exception:
        pass


def _check_workers(client) -> None:
    """Every worker runs what the client runs (provenance.worker_versions: the project, Python to
    its minor version, fmpy and the packages the FMUs' builders name), or the
    campaign is refused before any case: an FMU that embeds Python runs in the worker's own
    interpreter, so another numpy there is another result, or a failure in every case."""
    mine = provenance.worker_versions()
    project = provenance.distribution()
    try:
        theirs = client.run(provenance.worker_versions)
    except Exception as err:  # the project missing on a worker: the function cannot be unpickled there
        raise CampaignError(f"the Dask workers cannot run this project ({type(err).__name__}: {str(err)[:160]}); "
                            f"install {project} {mine.get(project)} with Python {mine['python']} "
                            f"on every worker") from None
    bad = []
    for address, v in sorted(theirs.items()):
        differs = [f"{k} {v.get(k)} (the client: {mine[k]})" for k in mine if v.get(k) != mine[k]]
        if differs:
            bad.append(f"worker {address} has " + ", ".join(differs))
    if bad:
        raise CampaignError("the Dask workers differ from the client, and so would their results: " + "; ".join(bad)
                            + "; install the client's versions on the workers")


def _systems_run(campaign) -> dict:
    """variant -> the system its cases run: the file's alone (""), or one per level of a factor
    that changes which FMU fills a component."""
    return campaign.systems or {"": campaign.system}


def _ship_fmus(client, systems: dict) -> dict[str, dict[str, str]]:
    """Each FMU of the systems to every worker once, as bytes (FmuStore); ``{variant: {component:
    sha256}}``."""
    import hashlib
    by_variant, store = {}, {}
    for variant, system in systems.items():
        by_variant[variant] = {}
        for c in system.components:
            data = Path(c.fmu).read_bytes()
            sha = hashlib.sha256(data).hexdigest()
            by_variant[variant][c.name] = sha
            store[sha] = (Path(c.fmu).name, data)
    # one plugin per set of FMUs: a campaign beside it on the same cluster keeps its own
    key = hashlib.sha256(",".join(sorted(store)).encode()).hexdigest()[:16]
    from .shipping import FmuStore  # imports distributed: only when a campaign runs
    client.register_plugin(FmuStore(store), name=f"{FmuStore.name}-{key}")
    return by_variant


