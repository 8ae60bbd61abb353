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
import json
import signal
import sys
import time
from importlib import resources
from pathlib import Path

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError, DavinciError
from davinci_fluids.runs import (
    CONFIG_NAME,
    growth_fit_lines,
    load_run_config,
    one_line,
    resource_limits,
    run_command,
)

#: kinds with a packaged starter config (davinci_fluids/examples/starter_KIND.toml)
STARTER_KINDS = ("channel", "pipe", "duct", "plane")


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
    n = sub.add_parser("init", help="write a commented starter config for a kind")
    n.add_argument("kind", choices=STARTER_KINDS, help="the flow to pose")
    n.add_argument("--out", help="the file to write (default: KIND.toml here)")
    n.add_argument("--force", action="store_true", help="replace an existing file")
    g = sub.add_parser("plot", help="(re)draw the figures of a run directory from its result.nc")
    g.add_argument("dir", help="a run directory (the --out of a run)")
    g.add_argument("--figure", action="append", default=[], metavar="NAME",
                   help="only this figure (repeatable): the file stem, e.g. profiles, "
                   "plug_growth, velocity_maps, plane_maps, plane_budgets")  # fmt: skip
    g.add_argument("--times", metavar="T1,T2,...",
                   help="only the snapshots nearest these times [s]")  # fmt: skip
    g.add_argument("--format", action="append", default=[], choices=("png", "pdf", "svg"),
                   help="file format (repeatable; default png)")  # fmt: skip
    s = sub.add_parser(
        "sweep", help="run a config for every combination of varied values, on Dask",
        description="Each member is a normal run (DIR/members/NAME, made as davinci run CONFIG "
        "--set KEY=VALUE would make it); DIR also gets members.csv (with each member's final "
        "state), fits.csv, thresholds.csv (where the final state changes along a varied key), "
        "sweep.nc or sweep.zarr (the members stacked, one dimension per varied key) and "
        "sweep_fits.png.",
    )  # fmt: skip
    s.add_argument("config", nargs="?", help="the base TOML config")
    s.add_argument(
        "--vary", action="append", default=[], metavar="KEY=V1,V2,...",
        help="a key and its values (repeatable), e.g. --vary material.friction=0.3,0.5,0.7",
    )  # fmt: skip
    s.add_argument("--zip", action="store_true",
                   help="pair the values of the keys in order instead of every combination")  # fmt: skip
    s.add_argument("--out", default="sweep", help="the sweep directory (default: ./sweep)")
    s.add_argument("--resume", metavar="DIR",
                   help="continue the sweep in DIR: rerun only missing or failed members")  # fmt: skip
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="a dask.distributed scheduler, e.g. tcp://host:8786 (default: "
                   "$DAVINCI_SCHEDULER, else a local cluster)")  # fmt: skip
    s.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: one per core)")  # fmt: skip
    s.add_argument("--format", choices=("auto", "netcdf", "zarr"), default="auto",
                   help="the stacked product: sweep.nc, or sweep.zarr written chunk by chunk "
                   "(default auto: Zarr above 1 GiB of members' data)")  # fmt: skip
    s.add_argument("--quiet", action="store_true", help="no progress bar or summary")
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


def _run_directory(directory: str) -> tuple[Path, Path]:
    """The run directory a command reads, and its result.nc (a one-line error without one)."""
    out = Path(directory)
    result = out / "result.nc"
    if not out.is_dir() or not result.is_file():
        raise ConfigError("DIR", f"{out} holds no run (no result.nc); give the --out of a run")
    return out, result


def _info(args) -> int:
    """``davinci info DIR``: what the run in DIR was, from its own files (nothing is rerun)."""

    import numpy as np
    import xarray as xr

    from davinci_fluids.analysis.plug_table import plug_table
    from davinci_fluids.io.rundir import read_manifest

    out, result = _run_directory(args.dir)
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
        records = len(plug_table(ds)["time"])
        lines.append(f"  plugs: {records} records; events: {counts}")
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


def _init(args) -> int:
    """``davinci init KIND``: the packaged, commented starter config of a kind."""
    from davinci_fluids.io.output import atomic_write_text

    text = resources.files("davinci_fluids.examples").joinpath(f"starter_{args.kind}.toml")
    out = Path(args.out or f"{args.kind}.toml")
    if out.exists() and not args.force:
        raise ConfigError("--out", f"{out} exists; pass --force to replace it, or choose "
                          "another --out")  # fmt: skip
    if out.exists() and not out.is_file():
        raise ConfigError("--out", f"{out} is not a regular file")
    atomic_write_text(out, text.read_text("utf-8"))
    print(f"wrote {out}: run it with davinci run {out}")
    return 0


def _plot(args) -> int:
    """``davinci plot DIR``: every figure of the run again, from result.nc and summary.json."""
    import numpy as np
    import xarray as xr

    from davinci_fluids.io.output import atomic_write
    from davinci_fluids.plotting import figure_files

    out, result = _run_directory(args.dir)
    summary = out / "summary.json"
    fits = json.loads(summary.read_text()).get("plugs", []) if summary.is_file() else []
    with xr.open_dataset(result, engine="h5netcdf") as ds:
        ds = ds.load()
    if args.times:
        try:
            wanted = [float(t) for t in args.times.split(",")]
        except ValueError:
            raise ConfigError("--times", f"expected numbers such as 0,0.01,0.05, got "
                              f"{args.times!r}") from None  # fmt: skip
        index = sorted({int(np.argmin(np.abs(ds.time.values - t))) for t in wanted})
        ds = ds.isel(time=index)
    drawers = figure_files(ds, fits)
    names = {Path(n).stem: draw for n, draw in drawers.items()}
    unknown = [f for f in args.figure if f not in names]
    if unknown:
        raise ConfigError("--figure", f"{unknown[0]!r} is not a figure of this run; it has: "
                          f"{', '.join(names) or 'none'}")  # fmt: skip
    written = []
    for stem, draw in names.items():
        if args.figure and stem not in args.figure:
            continue
        for fmt in args.format or ["png"]:
            atomic_write(out / f"{stem}.{fmt}", draw)
            written.append(f"{stem}.{fmt}")
    print(f"{out}: drew {', '.join(written) or 'no figure (this run has none)'}")
    return 0


def _sweep(args) -> int:
    """``davinci sweep``: the members on Dask, then the member table's verdict."""
    from davinci_fluids.studies.sweeps import parse_vary, sweep

    out = Path(args.resume or args.out)
    started = time.perf_counter()
    ds = sweep(
        args.config, parse_vary(args.vary), out, mode="zip" if args.zip else "product",
        scheduler=args.scheduler, workers=args.workers, resume=bool(args.resume),
        progress=False if args.quiet else None, format=args.format,
    )  # fmt: skip
    members = json.loads(ds.attrs["members"])
    failed = [m for m in members if m["status"] != "complete"]
    if not args.quiet:
        print(f"davinci: sweep of {len(members)} members in {time.perf_counter() - started:.1f} s"
              f" -> {out}/ ({len(members) - len(failed)} complete, {len(failed)} failed)")  # fmt: skip
    if not args.quiet:
        for t in json.loads(ds.attrs.get("thresholds", "[]")):
            others = "".join(f", {k} = {v}" for k, v in t["others"].items())
            print(f"  threshold of {t['key']} in [{t['below']:g}, {t['above']:g}]{others}: "
                  f"{t['state_below']} below, {t['state_above']} above")  # fmt: skip
    for m in failed:
        print(f"davinci: member {m['name']} failed: {m['error']}", file=sys.stderr)
    if failed:
        print(f"davinci: rerun the failed members with: davinci sweep --resume {out}",
              file=sys.stderr)  # fmt: skip
    return 1 if failed else 0


def _validate(args) -> int:
    from davinci_fluids.api import build, build_simulation

    config = load_run_config(args.config, args.overrides)
    # every object built and every profile evaluated; no ds.davinci, so no xarray to load
    build_simulation(config, **resource_limits(args), accessor=False)
    print(
        f"{args.config}: valid ({build(config).description}, method {config.run.method}, "
        f"t_end {config.run.t_end:g} s)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``davinci`` command: one error boundary for every command."""
    # SIGTERM outside the time loop (which stops cleanly on it) is a Ctrl-C: one line, 130;
    # installed before the arguments are parsed, so that it holds from the first instant
    previous = _terminate_as_interrupt()
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_lost_interrupts(previous_hook)
    try:
        code = _command(argv)
    finally:
        sys.unraisablehook = previous_hook
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if code == 130:
        _forget_caught_interrupts()
    return code


def _forget_caught_interrupts() -> None:
    """Keep the exit code 130 of an interrupt that the command line has reported.

    CPython 3.11 marks a KeyboardInterrupt that escapes code run by ``exec`` of a string as
    unhandled (its flag ``_Py_UnhandledKeyboardInterrupt``, set in ``run_eval_code_obj``)
    even when a caller catches it, and a process started as ``python -m davinci_fluids``
    then ends itself by SIGINT (exit status −2) instead of returning 130. ``dataclasses`` and
    pydantic make their classes' methods with such code while the package loads, so a Ctrl-C
    in the first second of a run met it: 5 runs of 30 interrupted 0.2–0.8 s after their
    start. The interrupt has been reported, so the flag is cleared; on a Python without that
    symbol nothing is done.
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (AttributeError, OSError, ValueError):  # another Python: no such flag to clear
        pass


def _interrupted(exc: BaseException) -> bool:
    """Whether an exception is a Ctrl-C in disguise: Python's class machinery wraps an
    interrupt that lands in a ``__set_name__`` hook (pydantic's, while its models are made)
    in a RuntimeError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _command(argv: list[str] | None) -> int:
    """Parse the arguments and run the command, every failure as one line and its exit code."""
    try:
        # argparse builds its parsers in milliseconds, but far more slowly on a loaded
        # machine: an interrupt then is the user's as much as one a second later (seen in CI)
        args = _parser().parse_args(argv)
    except KeyboardInterrupt:
        print("davinci: interrupted", file=sys.stderr)
        return 130
    try:
        import numpy as np

        # floating-point overflow is checked where it matters (the state, the budgets) and
        # reported in one line; numpy's own warnings would break that promise
        with np.errstate(all="ignore"):
            if args.command == "validate":
                return _validate(args)
            if args.command == "info":
                return _info(args)
            if args.command == "sweep":
                return _sweep(args)
            if args.command == "init":
                return _init(args)
            if args.command == "plot":
                return _plot(args)
            return run_command(args)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"davinci: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except DavinciError as exc:
        if args.debug:
            raise
        print(f"davinci: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("davinci: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a file that vanished: the run failed, not the input
        if args.debug:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"davinci: error: {one_line(f'{where}{exc.strerror or exc}')}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if _interrupted(exc):
            print("davinci: interrupted", file=sys.stderr)
            return 130
        if args.debug:
            raise
        print(f"davinci: error: internal error ({type(exc).__name__}: {one_line(exc)}); rerun "
              "with --debug for the traceback", file=sys.stderr)  # fmt: skip
        return 1


def _quiet_lost_interrupts(previous_hook):
    """An unraisable-exception hook that keeps a lost Ctrl-C off the screen.

    A KeyboardInterrupt raised while Python runs a callback that cannot raise (importlib's
    module-lock weakref callbacks, while NumPy or numba load) is lost: the interpreter prints
    "Exception ignored" with a traceback and goes on, so the run goes on too, as when a
    library absorbs the signal.  The promise of the command line is one line or none, never
    a traceback: such an interrupt is dropped silently (a second Ctrl-C, once the time loop
    runs, stops the run as usual).  Delivering it again instead (raising SIGINT from the
    hook) was tried: the signal could then arrive after the error boundary had already
    reported an interrupt.  Other unraisable exceptions go to the previous hook.
    """

    def hook(unraisable) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            return
        previous_hook(unraisable)

    return hook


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
