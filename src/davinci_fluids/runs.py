"""The run commands' lifecycle: ``davinci run`` and ``davinci run --resume`` on a run
directory (lock, stored config, manifest last, resume from the checkpoint), shared by the
command line (:mod:`davinci_fluids.cli`) and by sweeps (:mod:`davinci_fluids.studies.sweeps`),
so a sweep's member is made exactly as ``davinci run`` makes a run.

The functions take the parsed arguments of ``davinci run`` (an :class:`argparse.Namespace`
with ``config``, ``out``, ``resume``, ``overwrite``, ``quiet``, ``overrides``,
``max_memory`` and ``max_steps``), return the exit code, and raise
:class:`~davinci_fluids.errors.ConfigError` for bad input (the command line's error boundary
turns it into one line and exit code 2).
"""

from __future__ import annotations

import json
import sys
import time
from importlib import resources
from pathlib import Path

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError, DavinciError, SimulationError

DEFAULT_EXAMPLE = "paper_parabola.toml"
CONFIG_NAME = "config.toml"


def resource_limits(args) -> dict[str, float | None]:
    """The resource limits the flags set (None: the defaults of io.resources)."""
    gib = args.max_memory
    return {"max_memory": None if gib is None else gib * 2**30, "max_steps": args.max_steps}


def default_config_text() -> str:
    return resources.files("davinci_fluids.examples").joinpath(DEFAULT_EXAMPLE).read_text("utf-8")


def load_run_config(config_path: str | None, overrides: list[str] | None = None):
    from davinci_fluids.io.config import apply_overrides, load_config, parse_config

    if config_path is None:
        import tomllib

        return parse_config(apply_overrides(tomllib.loads(default_config_text()), overrides or []))
    return load_config(config_path, overrides or [])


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
            one_line(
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


def run_command(args) -> int:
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
        return resume_command(args)
    config = load_run_config(args.config, args.overrides)
    out = Path(args.out or config.output.dir)
    # every object is built (and every profile evaluated) before anything on disk is touched
    sim = build_simulation(
        config, checkpoint_dir=out, progress=False if args.quiet else None, **resource_limits(args)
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


def resume_command(args) -> int:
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
            config,
            checkpoint_dir=out,
            progress=False if args.quiet else None,
            **resource_limits(args),
        )
        if sim.__class__.__name__ == "FrontTrackingSimulation":
            raise ConfigError("--resume", "front-tracking runs have no checkpoints; run again")
        state = checkpoint.state
        sim.check_resumable(state)
        return _finish(sim, config, out, args, state, rerun=state.status != "complete")


def _print_summary(ds, out: Path, elapsed: float) -> None:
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
    for name, why in summary.get("figures_skipped", {}).items():
        print(f"  no {name}: {why}")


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


def one_line(message: object) -> str:
    """The message with control characters escaped: a key or a path from the user may hold a
    newline, and an error is one line."""
    text = str(message)
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
