"""The ``davinci`` command line: a thin layer over :mod:`davinci_fluids.api`.

Exit codes: 0 success; 1 a run that failed (non-finite state), outputs kept up to the last
good snapshot; 2 bad input (one line naming the key, nothing on disk touched);
130 interrupted (outputs so far written, resumable with ``--resume``).
"""

from __future__ import annotations

import argparse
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
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a config (default: the paper's example)")
    r.add_argument("config", nargs="?", help="TOML config; omitted: the built-in paper example")
    r.add_argument("--out", help="output directory (default: [output] dir of the config)")
    r.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR")
    r.add_argument(
        "--overwrite", action="store_true", help="start afresh over an unfinished run's checkpoint"
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    v = sub.add_parser("validate", help="check a config without running it")
    v.add_argument("config")
    return p


def _default_config_text() -> str:
    return resources.files("davinci_fluids.examples").joinpath(DEFAULT_EXAMPLE).read_text("utf-8")


def _load(config_path: str | None):
    from davinci_fluids.io.config import load_config, parse_config

    if config_path is None:
        import tomllib

        return parse_config(tomllib.loads(_default_config_text()))
    return load_config(config_path)


def _validate(args) -> int:
    from davinci_fluids.api import build, build_simulation

    config = _load(args.config)
    build_simulation(config)  # builds every object: profiles evaluated, solver checks
    print(
        f"{args.config}: valid ({build(config).description}, method {config.run.method}, "
        f"t_end {config.run.t_end:g} s)"
    )
    return 0


def _run(args) -> int:
    from davinci_fluids.api import build_simulation, summarize
    from davinci_fluids.io.config import config_to_toml, load_config
    from davinci_fluids.io.output import atomic_write_text, write_outputs
    from davinci_fluids.simulation.simulation import CHECKPOINT_NAME, load_checkpoint

    resume_state = None
    if args.resume:
        out = Path(args.resume)
        if args.config:
            raise ConfigError(
                "--resume", "takes the config from DIR/config.toml; do not pass CONFIG too"
            )
        config = load_config(out / CONFIG_NAME)
        resume_state = load_checkpoint(out)
        if resume_state.status == "complete":
            print(f"{out}: run already complete", file=sys.stderr)
            return 0
    else:
        config = _load(args.config)
        out = Path(args.out or config.output.dir)
    sim = build_simulation(config, checkpoint_dir=out, progress=False if args.quiet else None)
    if resume_state is None and (out / CHECKPOINT_NAME).exists() and not args.overwrite:
        raise ConfigError(
            "--out",
            f"{out} holds an unfinished run's checkpoint; continue it with --resume {out} or pass --overwrite",
        )
    if sim.__class__.__name__ == "FrontTrackingSimulation" and resume_state is not None:
        raise ConfigError("--resume", "front-tracking runs have no checkpoints; run again")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / CONFIG_NAME, config_to_toml(config))
    started = time.perf_counter()
    failure = None
    try:
        ds = sim.run(resume=resume_state) if resume_state is not None else sim.run()
    except SimulationError as exc:
        failure = exc
        ds = sim.dataset()
    write_outputs(ds, out, summarize(ds, config), figures=config.output.figures)
    elapsed = time.perf_counter() - started
    status = ds.attrs.get("status", "complete")
    if failure is not None:
        print(
            f"davinci: error: {failure}; outputs up to t = {float(ds.time[-1]):.6g} s in {out}",
            file=sys.stderr,
        )
        return 1
    if status == "interrupted":
        print(
            f"davinci: interrupted at t = {float(ds.time[-1]):.6g} s; snapshots so far in {out}; continue with: davinci run --resume {out}",
            file=sys.stderr,
        )
        return 130
    (out / CHECKPOINT_NAME).unlink(missing_ok=True)
    if not args.quiet:
        _print_summary(ds, out, elapsed)
    return 0


def _print_summary(ds, out: Path, elapsed: float) -> None:
    import json

    summary = json.loads((out / "summary.json").read_text())
    print(
        f"davinci: {ds.attrs.get('method')} run to t = {float(ds.time[-1]):.6g} s in {elapsed:.1f} s -> {out}/"
    )
    if summary.get("steps"):  # a kind whose steps are certified reports them
        print(
            f"  {summary['steps']} steps, every one certified: max relative gap "
            f"{summary['max_step_gap']:.2e} <= tolerance {summary['tolerance']:.0e} "
            f"({summary['mean_iterations']:.0f} iterations per step on average)"
        )
    for p in summary["plugs"]:
        line = f"  plug {p['plug_id']} ({p['kind']}): {p['size']} ~ {p['fit_prefactor']:.4g} t^{p['fit_exponent']:.4f}"
        if p["analytic_prefactor"] is not None:
            line += f"  (analytic {p['analytic_prefactor']:.4g} t^{p['analytic_exponent']:.4f})"
        elif p["analytic_exponent"] is not None:
            line += f"  (analytic exponent {p['analytic_exponent']:.4f})"
        print(line)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``davinci`` command."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "validate":
            return _validate(args)
        return _run(args)
    except ConfigError as exc:
        print(f"davinci: error: {exc}", file=sys.stderr)
        return 2
    except DavinciError as exc:
        print(f"davinci: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("davinci: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
