"""One way in: config (or objects) → simulation → run → Dataset, shared with the CLI.

A config's ``[geometry] kind`` picks a registered :class:`~davinci_fluids.io.registry.Kind`
(:mod:`davinci_fluids.io.kinds` registers the channel, the pipe and the duct); its builder makes
the model objects, the domain and the stepper; the time loop
(:class:`~davinci_fluids.simulation.Simulation`) runs it; the kind's summary fits the growth
laws.  No ``if kind ==`` anywhere on this path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import Config, config_to_toml, inline_parameters, parse_config
from davinci_fluids.io.kinds import summarize  # registers the built-in kinds
from davinci_fluids.io.registry import Built, kind_of
from davinci_fluids.simulation import FrontTrackingSimulation, Simulation

if TYPE_CHECKING:  # xarray is loaded by the time loop's Dataset, not by a validation
    import xarray as xr


def _config(config: Config | dict[str, Any]) -> Config:
    return config if isinstance(config, Config) else parse_config(config)


def build(config: Config | dict[str, Any]) -> Built:
    """The model objects, domain and stepper a config describes (validated on construction);
    ``[parameters]`` are substituted into the expressions first (:func:`inline_parameters`)."""
    config = inline_parameters(_config(config))
    return kind_of(config).build(config)


def build_model(config: Config | dict[str, Any]) -> tuple[Any, Any, Any]:
    """(material, forcing, domain) of a config (validated on construction)."""
    built = build(config)
    return built.model["material"], built.model["forcing"], built.domain


def input_hashes(config: Config) -> dict[str, str]:
    """SHA-256 of every input file a config names (a mask), by config key: stored in
    checkpoints and outputs, and checked when a run is resumed."""
    from davinci_fluids.simulation.checkpoint import sha256_file

    out = {}
    for name, value in config.geometry:
        if name == "mask" and isinstance(value, str) and Path(value).is_file():
            out[f"geometry.{name}"] = sha256_file(value)
    return out


def build_simulation(
    config: Config | dict[str, Any],
    *,
    checkpoint_dir: str | Path | None = None,
    progress: bool | None = None,
    max_memory: float | None = None,
    max_steps: float | None = None,
    accessor: bool = True,
) -> Simulation | FrontTrackingSimulation:
    """A ready-to-run simulation from a config (a :class:`Config` or a dict as in TOML).

    The run's size is estimated from the config first, and a run above ``max_memory`` [bytes;
    default half the physical memory] or ``max_steps`` [default 10⁸] is refused before
    anything is allocated (:mod:`davinci_fluids.io.resources`). With ``accessor`` (the
    default) the run's Dataset has ``ds.davinci`` (:mod:`davinci_fluids.accessor`, which loads
    xarray); ``davinci validate`` passes ``False``, so that it builds every object and
    evaluates every profile with neither xarray nor SciPy's analysis loaded (its start-up:
    benchmarks/RESULTS.md).
    """
    if accessor:
        import davinci_fluids.accessor  # noqa: F401  (registers ds.davinci)
    from davinci_fluids.io.resources import check

    written = _config(config)
    # the config as written (names and all) is stored and resumed from; the model is built
    # from the one with the parameters' numbers in its expressions
    config = inline_parameters(written)
    check(config, max_memory=max_memory, max_steps=max_steps)
    kind = kind_of(config)
    built = kind.build(config)
    hashes = input_hashes(config)
    provenance: dict[str, Any] = {"config": config_to_toml(written),
                                  "davinci_fluids_version": __version__}  # fmt: skip
    if hashes:
        provenance["input_files"] = json.dumps(hashes)
    run = config.run
    if run.method != "grid":
        if kind.driver is None:
            raise ConfigError(
                "run.method", f"kind {kind.name!r} is solved with method = 'grid' only"
            )
        return kind.driver(config, built, provenance)
    return Simulation(
        built.stepper, config.initial.resolved(config.geometry.kind), t_end=run.t_end,
        dt=run.dt, snapshots=run.snapshots, checkpoint_dir=checkpoint_dir,
        checkpoint_every=run.checkpoint_every, progress=progress, provenance=provenance,
        input_hashes=hashes,
    )  # fmt: skip


def run(config: Config | dict[str, Any], out_dir: str | Path | None = None) -> xr.Dataset:
    """Run a config and return its Dataset, with the run's summary on it; with ``out_dir``,
    also write result.nc, plugs.csv, summary.json and the figures.

    The summary (growth-law fits with their verdicts, certificates, events: summary.json) is
    the Dataset's ``summary`` attribute, read as a dict with ``ds.davinci.summary``; result.nc
    carries it too.
    """
    from davinci_fluids.io.output import with_summary, write_run

    config = _config(config)
    sim = build_simulation(config, checkpoint_dir=out_dir)
    ds = sim.run()
    summary = summarize(ds, config)
    if out_dir is not None:
        write_run(ds, out_dir, summary, figures=config.output.figures)
    else:
        with_summary(ds, summary)
    return ds


__all__ = [
    "ConfigError",
    "build",
    "build_model",
    "build_simulation",
    "input_hashes",
    "run",
    "summarize",
]
