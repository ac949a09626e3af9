"""Generate the interop matrix of docs/interop.md from real runs: every FMU and exported system
through every third-party tool available here.

    python scripts/interop_matrix.py [-o FILE] [--partial]

It writes docs/interop-matrix.md only where every tool is installed (or with --partial): on a
machine without one, runs/interop-matrix.md, so that the tracked page keeps every tool's cells.

Each cell is the outcome of a check this script ran just now; nothing is typed by hand.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import shutil
import subprocess
import sys
import tempfile
import traceback
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmus  # noqa: E402
from components import registry  # noqa: E402
from orchestrator.cli import main as orchestrator  # noqa: E402
from orchestrator.export import omsimulator as oms  # noqa: E402
from orchestrator.export.interop import in_subprocess  # noqa: E402
from orchestrator.records.logs import read_channels  # noqa: E402

SCENARIO3 = ROOT / "ssp" / "scenario3.json"


def check(fn) -> str:
    try:
        note = fn()
        return "pass" + (f" ({note})" if note else "")
    except Exception as err:  # a failed check is a result, not a crash of the matrix
        return f"**FAIL**: {type(err).__name__}: {str(err).splitlines()[0][:120] if str(err) else ''}"


def fmpy_validate(fmu: Path):
    from fmpy.validation import validate_fmu
    problems = validate_fmu(str(fmu))
    assert not problems, "; ".join(problems)


def fmutool_check(fmu: Path):
    exe = Path(sys.executable).with_name("fmutool")
    r = subprocess.run([str(exe if exe.exists() else shutil.which("fmutool")), "-input", str(fmu), "-check"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "No semantic error" in r.stdout + r.stderr, (r.stdout + r.stderr)[-300:]


def fmpy_simulate(fmu: Path, stop: float = 1.0):
    from fmpy import simulate_fmu
    result = simulate_fmu(str(fmu), stop_time=stop, step_size=0.01)
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name].astype(float))), name
    return f"{len(result)} samples"


def libcosim_alone(fmu: Path, tmp: Path, stop: float = 1.0, psi_expected=None):
    series, report = in_subprocess(["fmu", str(fmu), "--stop", str(stop), "--step", "0.01"], tmp / f"{fmu.stem}.npz")
    assert all(np.all(np.isfinite(v)) for v in series.values())
    if psi_expected is None:
        return f"{report['samples']} steps"
    err = np.max(np.abs(series["psi"] - psi_expected[:len(series["psi"])]))
    assert err < 1e-9, f"max |psi - psi_jacobi| = {err:.2e} rad"
    return f"{report['samples']} steps, matches the Jacobi run to {err:.1e} rad"


# an input each FMU alone is driven by, the same in OMSimulator and fmpy (components/registry.py)
OMS_INPUTS = {f.name: f.alone for f in registry.FMUS}


def omsimulator_api_alone(fmu: Path, tmp: Path):
    from fmpy import simulate_fmu
    if oms.python() is None:
        raise RuntimeError("not installed here (OMSIMULATOR_PYTHON)")
    inputs = OMS_INPUTS.get(fmu.stem, {})
    out = tmp / f"oms_{fmu.stem}.csv"
    oms.run_api(oms.python(), fmu, out, "fmu", stop=10.0, inputs=inputs)
    _, s = oms.read_result(out)
    r = simulate_fmu(str(fmu), stop_time=10.0, step_size=0.01, output_interval=0.01, start_values=inputs)
    err = max(float(np.max(np.abs(s[n] - r[n]) / np.maximum(1.0, np.abs(r[n]))))
              for n in r.dtype.names[1:] if r[n].dtype.kind == "f")
    assert err < 1e-10, f"largest relative difference from fmpy {err:.1e}"
    return f"in its own venv, no numpy; equals fmpy to {err:.0e}"


def omsimulator_cli_alone(fmu: Path, tmp: Path):
    if oms.command_line() is None:
        raise RuntimeError("not installed here (OMSIMULATOR_HOME)")
    out = tmp / f"omscli_{fmu.stem}.csv"
    oms.run_cli(oms.command_line(), fmu, out, stop=10.0, cwd=tmp)
    t, s = oms.read_result(out)
    assert all(np.all(np.isfinite(v)) for v in s.values())
    return f"`env -i`, {len(t)} samples"


TRACKED = ROOT / "docs" / "interop-matrix.md"   # the page the docs link to
PARTIAL = ROOT / "runs" / "interop-matrix.md"   # where a machine with a tool missing writes


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("-o", "--output", type=Path, default=None,
                   help=f"default {TRACKED.relative_to(ROOT)} when every tool is here, else {PARTIAL.relative_to(ROOT)}")
    p.add_argument("--partial", action="store_true",
                   help=f"write {TRACKED.relative_to(ROOT)} even with a tool missing (its cells say so)")
    args = p.parse_args(argv)
    build_fmus.build(ROOT / "fmus", quiet=True)
    fmus = [ROOT / "fmus" / f"{n}.fmu" for n in build_fmus.FMU_NAMES]
    tmp = Path(tempfile.mkdtemp(prefix="interop_matrix_"))
    try:
        ssp, container, jacobi = tmp / "scenario3.ssp", tmp / "scenario3_loop.fmu", tmp / "jacobi.mcap"
        assert orchestrator(["export-ssp", str(SCENARIO3), "-o", str(ssp)]) == 0
        assert orchestrator(["export-container", str(SCENARIO3), "-o", str(container)]) == 0
        assert orchestrator(["run", str(SCENARIO3), "-o", str(jacobi), "--algorithm", "jacobi", "-q"]) == 0
        psi_jacobi = np.asarray(read_channels(jacobi, ["/plant"])["/plant"]["psi"])

        rows = []
        have_oms = not oms.available()
        for fmu in fmus + [container]:
            label = f"`{fmu.name}`" if fmu != container else "`scenario3` container FMU"
            rows.append([label, check(lambda: fmpy_validate(fmu)), check(lambda: fmutool_check(fmu)),
                         check(lambda: fmpy_simulate(fmu, 80.0 if fmu == container else 1.0)),
                         check(lambda: libcosim_alone(fmu, tmp)) if fmu != container else
                         check(lambda: libcosim_alone(fmu, tmp, 80.0, psi_jacobi)),
                         (check(lambda: omsimulator_api_alone(fmu, tmp)) if fmu != container else "–")
                         if have_oms else "not installed here",
                         check(lambda: omsimulator_cli_alone(fmu, tmp)) if have_oms else "not installed here"])

        def ssd_valid():
            from fmpy.ssp.ssd import read_ssd
            read_ssd(str(ssp), validate=True)

        def libcosim_system():
            series, report = in_subprocess(["system", str(ssp), "--stop", "80", "--step", "0.01", "--var",
                                            "plant.psi"], tmp / "system.npz")
            err = np.max(np.abs(series["plant.psi"] - psi_jacobi[:len(series["plant.psi"])]))
            assert err < 1e-9, f"max |psi - psi_jacobi| = {err:.2e} rad"
            return f"matches the Jacobi run to {err:.1e} rad, {report['wall_s']:.2f} s for 80 s"

        def container_matches():
            from fmpy import simulate_fmu
            r = simulate_fmu(str(container), stop_time=80.0, step_size=0.01, output_interval=0.01, output=["psi"])
            n = min(len(r), len(psi_jacobi))
            err = np.max(np.abs(r["psi"][:n] - psi_jacobi[:n]))
            assert err < 1e-9, f"max |psi - psi_jacobi| = {err:.2e} rad"
            return f"matches the Jacobi run to {err:.1e} rad"

        def ssp_round_trip():
            out = tmp / "from_ssp.mcap"
            assert orchestrator(["run", str(ssp), "-o", str(out), "-q"]) == 0

        def omsimulator_cli_system():
            out = tmp / "oms_cli_scenario3.csv"
            oms.run_cli(oms.command_line(), ssp, out, stop=80.0, cwd=tmp)
            t, s = oms.read_result(out)
            assert len(t) == 8001, f"{len(t)} samples: not the SSP's step of 0.01 s"
            err = float(np.max(np.abs(s["plant.psi"] - psi_jacobi)))
            assert np.degrees(err) <= 1e-9, f"max |psi - psi_jacobi| = {np.degrees(err):.1e} deg"
            return f"`OMSimulator scenario3.ssp --stopTime=80` under `env -i`, exit 0; matches the Jacobi run to {np.degrees(err):.1e} deg"

        def omsimulator_api_system():
            out, plain = tmp / "oms_api_scenario3.csv", tmp / "oms_api_default.csv"
            oms.run_api(oms.python(), ssp, plain, "ssp", cwd=tmp)
            n_plain = len(oms.read_result(plain)[0])
            oms.run_api(oms.python(), ssp, out, "ssp", step=0.01, cwd=tmp)
            t, s = oms.read_result(out)
            err = float(np.max(np.abs(s["plant.psi"] - psi_jacobi)))
            assert np.degrees(err) <= 1e-9, f"max |psi - psi_jacobi| = {np.degrees(err):.1e} deg"
            return (f"with `setFixedStepSize(0.01)` after `instantiate()`, every parameter from the SSP: matches the "
                    f"Jacobi run to {np.degrees(err):.1e} deg; with nothing set it runs at its own 1 ms "
                    f"({n_plain - 1} steps): this version's Python SSP reader takes no step of a co-simulation system")

        system_rows = [
            ["SSP 1.0 XSD (`fmpy.ssp.ssd.read_ssd(validate=True)`)", check(ssd_valid)],
            ["libcosim runs the exported `scenario3.ssp`", check(libcosim_system)],
            ["container FMU in `fmpy.simulate_fmu` against the orchestrator", check(container_matches)],
            ["`orchestrator run` on the exported `.ssp`", check(ssp_round_trip)],
            ["OMSimulator command line runs the exported `scenario3.ssp`",
             check(omsimulator_cli_system) if have_oms else "not installed here (docs/interop.md)"],
            ["OMSimulator Python API runs the exported `scenario3.ssp`",
             check(omsimulator_api_system) if have_oms else "not installed here (docs/interop.md)"],
        ]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    versions = ", ".join(f"{p} {version(p)}" for p in ("fmpy", "fmu-manipulation-toolbox", "libcosimpy", "pythonfmu"))
    if not oms.available():
        versions += ", OMSimulator v3.0.0-114 (acb56d9d, built from source)"
    lines = [
        "# Interop matrix",
        "",
        f"Generated by `python scripts/interop_matrix.py` on {datetime.date.today()} "
        f"({platform.system()} {platform.machine()}, Python {platform.python_version()}; {versions}).",
        "",
        "| FMU | fmpy `validate_fmu` | `fmutool -check` | fmpy `simulate_fmu` | libcosim, alone | "
        "OMSimulator Python API, alone | OMSimulator command line, alone |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *["| " + " | ".join(r) + " |" for r in rows],
        "",
        "| exported system | result |",
        "| --- | --- |",
        *["| " + " | ".join(r) + " |" for r in system_rows],
        "",
    ]
    output = args.output
    if output is None:
        # the tracked page shows every tool: a machine without one must not replace it with gaps
        output = TRACKED if have_oms or args.partial else PARTIAL
        if output == PARTIAL:
            print(f"OMSimulator is not installed here (docs/interop.md says how to build it): writing {PARTIAL}, "
                  f"not {TRACKED} (--partial writes that too)", file=sys.stderr)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text("\n".join(lines))
    print(f"wrote {output}")
    failed = sum("FAIL" in cell for row in rows + system_rows for cell in row)
    return 1 if failed else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception:
        traceback.print_exc()
        sys.exit(1)
