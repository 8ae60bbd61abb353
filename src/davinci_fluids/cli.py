"""The ``davinci`` command line: a thin layer over :mod:`davinci_fluids.api`.

Exit codes: 0 success; 1 a run that failed (non-finite state, a step that cannot be
certified, a full disk), outputs kept up to the last good snapshot; 2 bad input (one line naming
the key, nothing on disk touched); 130 interrupted (outputs so far written, resumable with
``--resume``).  Every failure is one line on stderr, never a traceback (``--debug`` shows
one).  The run directory's lifecycle (lock, manifest last, resume) is
:mod:`davinci_fluids.io.rundir`'s; docs/reliability.md says what each command promises.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from importlib import resources
from pathlib import Path

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError, DavinciError, SimulationError

DEFAULT_EXAMPLE = "paper_parabola.toml"
CONFIG_NAME = "config.toml"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="davinci",
        description="Simulate da Vinci fluids (dense granular flow with Coulomb friction).",
    )
    p.add_argument("--version", action="version", version=f"davinci-fluids {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a config (default: the paper's example)")
    r.add_argument("config", nargs="?", help="TOML config; omitted: the built-in paper example")
    r.add_argument("--out", help="output directory (default: [output] dir of the config)")
    r.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR")
    r.add_argument(
        "--overwrite", action="store_true",
        help="replace the run already in the output directory (finished or not)",
    )  # fmt: skip
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    v = sub.add_parser("validate", help="check a config without running it")
    v.add_argument("config")
    i = sub.add_parser(
        "info", help="what a run directory holds: status, config, certificates, plugs"
    )
    i.add_argument("dir", help="a run directory (the --out of a run)")
    for parser in (r, v):
        parser.add_argument(
            "--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
            help="change one config key (repeatable), e.g. --set material.friction=0.3; the "
            "config stored with the run is the one with these changes",
        )  # fmt: skip
        parser.add_argument(
            "--max-memory",
            type=float,
            metavar="GIB",
            help="largest estimated memory of a run (default: half of RAM)",
        )
        parser.add_argument("--max-steps", type=float, metavar="N",
                            help="largest number of steps of a run (default: 1e8)")  # fmt: skip
    return p


def _limits(args) -> dict[str, float | None]:
    """The resource limits the flags set (None: the defaults of io.resources)."""
    gib = args.max_memory
    return {"max_memory": None if gib is None else gib * 2**30, "max_steps": args.max_steps}


def _default_config_text() -> str:
    return resources.files("davinci_fluids.examples").joinpath(DEFAULT_EXAMPLE).read_text("utf-8")


def _load(config_path: str | None, overrides: list[str] | None = None):
    from davinci_fluids.io.config import apply_overrides, load_config, parse_config

    if config_path is None:
        import tomllib

        return parse_config(
            apply_overrides(tomllib.loads(_default_config_text()), overrides or [])
        )
    return load_config(config_path, overrides or [])


def _info(args) -> int:
    """``davinci info DIR``: what the run in DIR was, from its own files (nothing is rerun)."""
    import json

    import numpy as np
    import xarray as xr

    from davinci_fluids.io.rundir import read_manifest

    out = Path(args.dir)
    result = out / "result.nc"
    if not out.is_dir() or not result.is_file():
        raise ConfigError("DIR", f"{out} holds no run (no result.nc); give the --out of a run")
    manifest = read_manifest(out)
    if manifest is None:
        integrity = "no manifest (an unfinished or interrupted run)"
    else:
        problems = manifest.verify(out)
        integrity = "every output matches its manifest hash" if not problems else (
            "manifest problems: " + "; ".join(problems))  # fmt: skip
    with xr.open_dataset(result, engine="h5netcdf") as ds:
        attrs = dict(ds.attrs)
        lines = [
            f"{out}: {attrs.get('status', '?')} ({integrity})",
            f"  made by {attrs.get('package', 'davinci-fluids')} {attrs.get('version', '?')}, "
            f"method {attrs.get('method', '?')}, t_end {attrs.get('t_end', '?')} s, "
            f"{ds.sizes.get('time', 0)} snapshots, {attrs.get('steps_done', '?')} steps",
            f"  solver: {attrs.get('solver', '?')}",
        ]
        if "step_gap" in ds:
            gaps = ds.step_gap.values
            lines.append(f"  certificates: {gaps.size} steps, max relative gap {np.nanmax(gaps):.2e}"
                         + (f", tolerance {attrs['tolerance']}" if "tolerance" in attrs else ""))  # fmt: skip
        events = json.loads(attrs.get("events", "[]"))
        kinds = [e[1] for e in events]
        counts = ", ".join(f"{kinds.count(k)} {k}" + ("s" if kinds.count(k) != 1 else "")
                           for k in sorted(set(kinds))) or "none"  # fmt: skip
        lines.append(f"  plugs: {ds.sizes.get('plug_record', 0)} records; events: {counts}")
    summary = out / "summary.json"
    if summary.is_file():
        for fit in json.loads(summary.read_text()).get("plugs", []):
            lines.extend(growth_fit_lines(fit))
    config = out / CONFIG_NAME
    if config.is_file():
        lines.append(f"  config ({config}):")
        lines.extend(f"    {line}" for line in config.read_text().splitlines() if line.strip())
    print("\n".join(lines))
    return 0


def _validate(args) -> int:
    from davinci_fluids.api import build, build_simulation

    config = _load(args.config, args.overrides)
    build_simulation(config, **_limits(args))  # every object built, profiles evaluated
    print(
        f"{args.config}: valid ({build(config).description}, method {config.run.method}, "
        f"t_end {config.run.t_end:g} s)"
    )
    return 0


def _config_changes(old: str, new: str) -> str:
    """The keys whose values differ between two config texts, as ``key: old -> new``."""
    import tomllib

    def flat(text: str) -> dict[str, object]:
        out: dict[str, object] = {}

        def walk(prefix: str, table: dict) -> None:
            for k, v in table.items():
                if isinstance(v, dict):
                    walk(f"{prefix}{k}.", v)
                else:
                    out[prefix + k] = v

        walk("", tomllib.loads(text))
        return out

    a, b = flat(old), flat(new)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    shown = [f"{k}: {a.get(k, '(none)')!r} -> {b.get(k, '(none)')!r}" for k in keys[:4]]
    return "; ".join(shown) + (f"; and {len(keys) - 4} more" if len(keys) > 4 else "")


def _summary(ds, config) -> tuple[dict, str | None]:
    """summary.json, or a minimal one with the analysis error: the run's results are kept
    even when a fit cannot be made."""
    from davinci_fluids.api import summarize

    try:
        return summarize(ds, config), None
    except (DavinciError, ArithmeticError, ValueError) as exc:
        summary = {"method": ds.attrs.get("method"), "status": ds.attrs.get("status"),
                   "t_end": float(ds.time.values[-1]), "plugs": [],
                   "analysis_error": f"{type(exc).__name__}: {exc}", "version": __version__}  # fmt: skip
        return summary, str(exc)


def _finish(sim, config, out: Path, args, resume_state=None, *, rerun: bool = True) -> int:
    """Run (or only assemble) and write the outputs, the manifest last."""
    from davinci_fluids.io.output import write_run

    started = time.perf_counter()
    failure = None
    try:
        if not rerun:  # the loop had finished: rebuild the outputs from its checkpoint
            sim.state = resume_state
            ds = sim.dataset()
        elif resume_state is not None:
            ds = sim.run(resume=resume_state)
        else:
            ds = sim.run()
    except SimulationError as exc:
        failure = exc
        ds = sim.dataset()
    summary, analysis_error = _summary(ds, config)
    write_run(ds, out, summary, figures=config.output.figures)
    elapsed = time.perf_counter() - started
    status = ds.attrs.get("status", "complete")
    if failure is not None:
        print(
            _one_line(
                f"davinci: error: {failure}; outputs up to t = {float(ds.time[-1]):.6g} s in {out}"
            ),
            file=sys.stderr,
        )
        return 1
    if status == "interrupted":
        print(
            f"davinci: interrupted at t = {float(ds.time[-1]):.6g} s; snapshots so far in {out}; continue with: davinci run --resume {out}",
            file=sys.stderr,
        )
        return 130
    if analysis_error is not None:
        print(f"davinci: warning: the growth fits failed ({analysis_error}); the results are in "
              f"{out}", file=sys.stderr)  # fmt: skip
    if not args.quiet:
        _print_summary(ds, out, elapsed)
    return 0


def _run(args) -> int:
    from davinci_fluids.api import build_simulation
    from davinci_fluids.io.config import config_to_toml
    from davinci_fluids.io.output import atomic_write_text
    from davinci_fluids.io.rundir import (
        RunLock,
        clear_previous_run,
        holds_run,
        prepare_directory,
        remove_stale_temporaries,
    )
    from davinci_fluids.simulation.checkpoint import CHECKPOINT_NAME

    if args.resume:
        if args.config or args.overrides:
            raise ConfigError(
                "--resume", "takes the config from DIR/config.toml; do not pass CONFIG or --set"
            )
        return _resume(args)
    config = _load(args.config, args.overrides)
    out = Path(args.out or config.output.dir)
    # every object is built (and every profile evaluated) before anything on disk is touched
    sim = build_simulation(
        config, checkpoint_dir=out, progress=False if args.quiet else None, **_limits(args)
    )
    prepare_directory(out)
    with RunLock(out):
        remove_stale_temporaries(out)  # a killed writer's leftovers (we hold the lock)
        present = holds_run(out)
        if present and not args.overwrite:
            if CHECKPOINT_NAME in present:
                raise ConfigError(
                    "--out",
                    f"{out} holds an unfinished run's checkpoint; continue it with --resume {out} or pass --overwrite",
                )
            raise ConfigError(
                "--out", f"{out} holds another run ({', '.join(present)}); pass --overwrite to "
                "replace it, or choose another --out",
            )  # fmt: skip
        if args.overwrite:
            clear_previous_run(out)
        stored = out / CONFIG_NAME
        own = args.config is not None and stored.exists() and stored.samefile(args.config)
        if own and args.overrides:
            raise ConfigError(
                "--set", f"the config is {stored} itself, which keeps the run's config and is "
                "never rewritten; copy it elsewhere, or choose another --out",
            )  # fmt: skip
        if not own:  # the user's own config file is never rewritten
            atomic_write_text(stored, config_to_toml(config))
        return _finish(sim, config, out, args)


def _resume(args) -> int:
    from davinci_fluids.api import build_simulation, input_hashes
    from davinci_fluids.io.config import config_to_toml, load_config
    from davinci_fluids.io.rundir import RunLock, read_manifest, remove_stale_temporaries
    from davinci_fluids.simulation.checkpoint import CHECKPOINT_NAME, read_checkpoint

    out = Path(args.resume)
    if not out.is_dir():
        raise ConfigError("--resume", f"{out} is not a run directory")
    with RunLock(out):
        remove_stale_temporaries(out)  # a killed writer's leftovers (we hold the lock)
        if not (out / CHECKPOINT_NAME).exists():
            manifest = read_manifest(out)
            problems = manifest.verify(out) if manifest is not None else ["no manifest"]
            if manifest is not None and not problems:
                if manifest.status == "complete":
                    print(f"{out}: run already complete", file=sys.stderr)
                    return 0
                print(f"davinci: error: the run in {out} failed; nothing to resume",
                      file=sys.stderr)  # fmt: skip
                return 1
            raise ConfigError(
                "--resume", f"{out} holds no checkpoint and no complete run ({'; '.join(problems)});"
                " start it again with --overwrite",
            )  # fmt: skip
        checkpoint = read_checkpoint(out)
        config = load_config(out / CONFIG_NAME)
        if config_to_toml(config) != checkpoint.config:
            raise ConfigError(
                "--resume", f"{out / CONFIG_NAME} changed since the run started "
                f"({_config_changes(checkpoint.config, config_to_toml(config))}); restore it, or "
                "start again with --overwrite",
            )  # fmt: skip
        hashes = input_hashes(config)
        for key in sorted(set(hashes) | set(checkpoint.inputs)):
            if hashes.get(key) != checkpoint.inputs.get(key):
                raise ConfigError(
                    "--resume", f"the file of {key} changed since the run started; restore it, "
                    "or start again with --overwrite",
                )  # fmt: skip
        sim = build_simulation(
            config, checkpoint_dir=out, progress=False if args.quiet else None, **_limits(args)
        )
        if sim.__class__.__name__ == "FrontTrackingSimulation":
            raise ConfigError("--resume", "front-tracking runs have no checkpoints; run again")
        state = checkpoint.state
        sim.check_resumable(state)
        return _finish(sim, config, out, args, state, rerun=state.status != "complete")


def _print_summary(ds, out: Path, elapsed: float) -> None:
    import json

    summary = json.loads((out / "summary.json").read_text())
    print(
        f"davinci: {ds.attrs.get('method')} run to t = {float(ds.time[-1]):.6g} s in {elapsed:.1f} s -> {out}/"
    )
    if summary.get("steps"):  # a kind whose steps are certified reports them
        gap, tol = summary["max_step_gap"], summary["tolerance"]
        # a solver may certify a step on an absolute target (the plane: tolerance times the
        # step's energy scale), where the relative gap can exceed the tolerance
        bound = f"<= tolerance {tol:.0e}" if gap <= tol else (
            f"(each within tolerance {tol:.0e} of its step's energy scale)")  # fmt: skip
        print(
            f"  {summary['steps']} steps, every one certified: max relative gap {gap:.2e} "
            f"{bound} ({summary['mean_iterations']:.0f} iterations per step on average)"
        )
    if _number(summary.get("mass_drift")):  # a compressible run reports its budgets
        print(f"  mass drift {summary['mass_drift']:.2e}, {len(summary['plugs'])} plugs "
              "tracked (plugs.csv)")  # fmt: skip
    for p in summary["plugs"]:
        for line in growth_fit_lines(p):
            print(line)


def growth_fit_lines(p: dict) -> list[str]:
    """The summary lines of one growth fit: the fit with its uncertainty and window, the law,
    and the verdict (a warning line when the fit disagrees with the law)."""
    if not _number(p.get("fit_prefactor")) or not _number(p.get("fit_exponent")):
        return []  # no fit to show (written as null in summary.json)
    t0, t1 = p["fit_time_range"]
    fit = f"({p['fit_prefactor']:.4g} ± {p.get('fit_prefactor_error', float('nan')):.2g}) t^({p['fit_exponent']:.4f} ± {p.get('fit_exponent_error', float('nan')):.2g})"
    lines = [f"  plug {p['plug_id']} ({p['kind']}): {p['size']} ~ {fit}, "
             f"t in [{t0:.3g}, {t1:.3g}], {p['fit_points']} points, window ends at: "
             f"{p.get('window_end', '?')}"]  # fmt: skip
    status = p.get("law_status")
    if _number(p.get("analytic_prefactor")) and _number(p.get("analytic_exponent")):
        law = f"{p['analytic_prefactor']:.4g} t^{p['analytic_exponent']:.4f}"
        if _number(p.get("prefactor_at_analytic_exponent")):
            law += (f"; fitted at that exponent: {p['prefactor_at_analytic_exponent']:.4g}"
                    f" ± {p['prefactor_at_analytic_exponent_error']:.2g}")  # fmt: skip
        lines.append(f"    analytic {law}: {status}")
    elif _number(p.get("analytic_exponent")):
        lines.append(f"    analytic exponent {p['analytic_exponent']:.4f}: {status}")
    else:
        lines.append(f"    no analytic law: {p.get('law_note')}")
    if status == "disagrees":
        lines.append(f"    warning: the fit disagrees with the law: {p.get('law_note')}")
    return lines


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``davinci`` command: one error boundary for every command."""
    args = _parser().parse_args(argv)
    # SIGTERM outside the time loop (which stops cleanly on it) is a Ctrl-C: one line, 130
    previous = _terminate_as_interrupt()
    try:
        import numpy as np

        # floating-point overflow is checked where it matters (the state, the budgets) and
        # reported in one line; numpy's own warnings would break that promise
        with np.errstate(all="ignore"):
            if args.command == "validate":
                return _validate(args)
            if args.command == "info":
                return _info(args)
            return _run(args)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"davinci: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except DavinciError as exc:
        if args.debug:
            raise
        print(f"davinci: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("davinci: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a file that vanished: the run failed, not the input
        if args.debug:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"davinci: error: {_one_line(f'{where}{exc.strerror or exc}')}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if args.debug:
            raise
        print(f"davinci: error: internal error ({type(exc).__name__}: {_one_line(exc)}); rerun "
              "with --debug for the traceback", file=sys.stderr)  # fmt: skip
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _one_line(message: object) -> str:
    """The message with control characters escaped: a key or a path from the user may hold a
    newline, and an error is one line."""
    text = str(message)
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _terminate_as_interrupt():
    """Raise KeyboardInterrupt on SIGTERM; returns the previous handler (None off the main
    thread, where signals cannot be set)."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, interrupt)
    except ValueError:
        return None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
