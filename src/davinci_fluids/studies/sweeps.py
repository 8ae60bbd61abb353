"""Parameter sweeps: many runs of one config, in parallel on Dask, stacked into one Dataset.

A sweep is a base config and a set of varied keys (``material.friction = [0.3, 0.5, 0.7]``).
Its members are the Cartesian product of the values (``mode = "product"``) or the values
taken in step (``mode = "zip"``).  Each member is an ordinary run directory
(``DIR/members/m0000``: config.toml, result.nc, summary.json, checkpoint, manifest), made by
the same code path as ``davinci run BASE --set KEY=VALUE --out DIR/members/m0000``, so a member
can be inspected, resumed or rerun on its own and its result equals that command's.

The members run as tasks of a ``dask.distributed`` cluster: by default a local cluster of
single-threaded worker processes (one per core; the kernels hold the GIL, so threads would not
run in parallel); with ``scheduler`` (or ``DAVINCI_SCHEDULER``), an existing scheduler, so the
same sweep runs on many machines.  The sweep directory must then be on a file system that the
workers share.

Products of DIR, each written atomically:

- ``sweep.json``: the sweep's definition (base config text, varied keys and values, mode),
  written first, so that ``resume`` knows what the sweep is; ``base.toml``, the base config
  the members' ``--set`` items apply to;
- ``members.csv``: one row per member: its name, its values, status, error, wall time;
- ``fits.csv``: the growth-law fits of every member's plugs against the varied values;
- ``thresholds.csv``: where the final state of the members (flowing, rigid, at rest:
  :mod:`davinci_fluids.analysis.arrest`) changes between neighbouring values of one varied
  key, the others fixed: the bracket of the threshold, such as a duct's jamming threshold
  against gravity or friction (:func:`threshold_rows`);
- ``sweep.nc``: every member's result.nc stacked along one dimension per varied key (named by
  the key's last part; the full key in the attribute ``key``), or along ``member`` in zip
  mode; missing and failed members are NaN. A large sweep (over :data:`ZARR_FROM` bytes, or
  ``format="zarr"``) writes ``sweep.zarr`` instead, chunk by chunk;
- ``sweep_fits.png``: each fitted quantity against each varied key.

A member that fails (bad value, a step that cannot be certified, a crash of its worker) is
recorded with its one-line error and does not stop the others; resuming reruns only the
members that are missing, unfinished or failed.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import multiprocessing
import os
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from davinci_fluids._toml import _value as toml_value
from davinci_fluids.errors import ConfigError

SWEEP_FILE = "sweep.json"
BASE_FILE = "base.toml"
MEMBERS_DIR = "members"
MODES = ("product", "zip")
#: modules a local cluster's workers have imported before they start (forkserver preload:
#: worker_preload also loads the lazily imported modules and the channel's kernel)
WORKER_PRELOAD = ("davinci_fluids.studies.worker_preload", "davinci_fluids.studies.sweeps")
#: the environment variable that names a scheduler when none is given
SCHEDULER_ENV = "DAVINCI_SCHEDULER"
#: the stacked product's formats (``sweep(format=...)``, ``davinci sweep --format``)
FORMATS = ("auto", "netcdf", "zarr")
NETCDF_PRODUCT = "sweep.nc"
ZARR_PRODUCT = "sweep.zarr"
#: ``format="auto"`` writes Zarr above this many bytes of members' data (1 GiB: a NetCDF
#: product is built in memory, and its writer holds a second copy of the encoded file)
ZARR_FROM = 2**30
#: a worker sends its member's Dataset back (saving the sweep a second read of the file)
#: only below this size; a larger one is read from disk, lazily where the product is Zarr
RETURN_DATASET_BELOW = 64 * 2**20


@dataclass
class Member:
    """One run of a sweep: its name, its values of the varied keys, and its outcome."""

    name: str
    values: dict[str, Any]
    status: str = "missing"  # missing, complete, failed, interrupted
    error: str = ""
    seconds: float = float("nan")
    fits: list[dict[str, Any]] = field(default_factory=list)
    #: summary.json's ``arrest``: the final state (flowing, rigid, at_rest) and its onsets
    arrest: dict[str, Any] = field(default_factory=dict)
    #: the member's result.nc, read by the worker that ran it (None: read it from disk)
    data: Any = field(default=None, repr=False)
    #: the in-memory size of the member's result.nc (None: not known yet)
    nbytes: int | None = None

    def take(self, record: Mapping[str, Any]) -> None:
        """Take the outcome of a run of this member (:func:`run_member`'s record)."""
        self.status, self.error = record["status"], record.get("error", "")
        self.seconds, self.fits = record.get("seconds", float("nan")), record.get("fits", [])
        self.arrest = record.get("arrest", {})
        self.data, self.nbytes = record.get("dataset"), record.get("nbytes")

    def overrides(self) -> list[str]:
        """The ``--set`` items that make this member from the base config."""
        return [f"{key}={toml_value(value)}" for key, value in self.values.items()]


@dataclass
class SweepSpec:
    """A sweep's definition: the base config (TOML text, mask paths absolute), the varied keys
    with their values, and how they combine."""

    base: str
    vary: dict[str, list[Any]]
    mode: str = "product"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError("--mode", f"must be one of {', '.join(MODES)}, got {self.mode!r}")
        if not self.vary:
            raise ConfigError("--vary", "give at least one KEY=V1,V2,... to vary")
        for key, values in self.vary.items():
            parts = key.split(".")
            if len(parts) < 2 or not all(parts):
                raise ConfigError("--vary", f"{key!r} is not a dotted key such as "
                                  "material.friction")  # fmt: skip
            if not isinstance(values, list) or not values:
                raise ConfigError("--vary", f"{key}: give at least one value")
            if self.mode == "product" and len({toml_value(v) for v in values}) < len(values):
                raise ConfigError("--vary", f"{key}: a value is given twice")
        if self.mode == "zip" and len({len(v) for v in self.vary.values()}) > 1:
            sizes = ", ".join(f"{k}: {len(v)}" for k, v in self.vary.items())
            raise ConfigError("--vary", f"zip mode pairs the values, so every key needs as many "
                              f"values ({sizes})")  # fmt: skip

    def members(self) -> list[Member]:
        """The members in a fixed order (the last key varies fastest in product mode)."""
        keys = list(self.vary)
        if self.mode == "product":
            combos = itertools.product(*self.vary.values())
        else:
            combos = zip(*self.vary.values(), strict=True)
        width = max(4, len(str(self.size() - 1)))
        return [Member(f"m{i:0{width}d}", dict(zip(keys, combo, strict=True)))
                for i, combo in enumerate(combos)]  # fmt: skip

    def size(self) -> int:
        sizes = [len(v) for v in self.vary.values()]
        if self.mode == "zip":
            return sizes[0]
        n = 1
        for s in sizes:
            n *= s
        return n

    def dims(self, taken: set[str] | frozenset[str] = frozenset()) -> dict[str, str]:
        """Dimension name of each varied key: its last part, or the whole key with ``_`` for
        dots where two keys share a last part or it names a variable of the results
        (``taken``: ``initial.velocity`` is ``initial_velocity``, as ``velocity`` is the
        field)."""
        last = [k.split(".")[-1] for k in self.vary]
        return {k: (name if last.count(name) == 1 and name not in taken else k.replace(".", "_"))
                for k, name in zip(self.vary, last, strict=True)}  # fmt: skip

    def to_json(self) -> str:
        return json.dumps({"base": self.base, "vary": self.vary, "mode": self.mode}, indent=1)

    @classmethod
    def from_json(cls, text: str) -> SweepSpec:
        data = json.loads(text)
        return cls(base=data["base"], vary=data["vary"], mode=data["mode"])


def parse_vary(items: Sequence[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2,...`` items (``davinci sweep --vary``) as ``{key: [values]}``.

    The values are read as one TOML array (``0.3,0.5``; ``[32,32],[64,64]``; ``true,false``);
    text that is not one is split at commas into strings, so
    ``--vary initial.velocity=1-x**2,4*x*(1-x)`` needs no quotes.
    """
    out: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not text.strip():
            raise ConfigError("--vary", f"expected KEY=V1,V2,... such as "
                              f"material.friction=0.3,0.5, got {item!r}")  # fmt: skip
        if key in out:
            raise ConfigError("--vary", f"{key} is varied twice; give all its values at once")
        try:
            values = tomllib.loads(f"v = [{text.strip()}]")["v"]
        except (tomllib.TOMLDecodeError, ValueError, RecursionError):
            values = [v.strip() for v in text.split(",")]
        out[key] = values
    return out


def base_config_text(config: str | os.PathLike | Mapping[str, Any]) -> str:
    """The base config as TOML text, with a relative mask path made absolute (a member runs
    from its own directory).  Validated, so a bad base is one error before anything runs."""
    from davinci_fluids._toml import dumps
    from davinci_fluids.io.config import Config, config_to_toml, parse_config, read_config_table

    if isinstance(config, Config):
        return config_to_toml(config)
    data = dict(config) if isinstance(config, Mapping) else read_config_table(config)
    parse_config(json.loads(json.dumps(data)))  # validates a copy (the schema may change it)
    return dumps(data)


# --------------------------------------------------------------------------------------------
# one member (runs on a worker)


def run_member(config_path: str, overrides: list[str], out: str) -> dict[str, Any]:
    """Run (or resume) one member exactly as ``davinci run CONFIG --set ... --out OUT`` does;
    returns its record (status, error, seconds, fits).  Never raises for the member's own
    failure: a bad value, a failed run or an internal error is the record's ``error``."""
    import numba
    import numpy as np

    from davinci_fluids import runs
    from davinci_fluids.io.rundir import read_manifest
    from davinci_fluids.simulation.checkpoint import CHECKPOINT_NAME

    started = time.perf_counter()
    out_dir = Path(out)
    record: dict[str, Any] = {"status": "failed", "error": "", "fits": [], "arrest": {}}
    # the members share the machine's cores: one compiled-loop thread each (the plane's dual
    # loop runs over numba's threads, solvers/plane/_dual_kernel.py)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        resume = (out_dir / CHECKPOINT_NAME).exists()
        # the arguments of: davinci run CONFIG --set ... --out OUT --quiet --overwrite
        # (or: davinci run --resume OUT --quiet, where a checkpoint was left)
        args = argparse.Namespace(
            config=None if resume else config_path, out=None if resume else str(out_dir),
            resume=str(out_dir) if resume else None, overwrite=not resume, quiet=True,
            overrides=[] if resume else list(overrides), max_memory=None, max_steps=None,
        )  # fmt: skip
        with np.errstate(all="ignore"):
            code = runs.run_command(args)
        manifest = read_manifest(out_dir)
        if code == 0 and manifest is not None and manifest.status == "complete":
            record["status"] = "complete"
        elif code == 130:
            record.update(status="interrupted", error="interrupted; resume the sweep")
        else:
            status = manifest.status if manifest is not None else f"exit code {code}"
            record["error"] = status
        record["fits"], record["arrest"] = _member_summary(out_dir)
        if record["status"] == "complete":
            import xarray as xr

            # read here, on the worker, in parallel with the other members: the sweep stacks
            # it without opening every result.nc again one after the other (unless it is
            # large: then the sweep reads it itself, lazily)
            with xr.open_dataset(out_dir / "result.nc", engine="h5netcdf") as ds:
                record["nbytes"] = int(ds.nbytes)
                if record["nbytes"] < RETURN_DATASET_BELOW:
                    record["dataset"] = ds.load()
    except ConfigError as exc:
        record["error"] = f"bad value: {exc}"
    except Exception as exc:  # noqa: BLE001 - a member's failure is its record, not the sweep's
        record["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        numba.set_num_threads(threads)
    record["error"] = runs.one_line(record["error"])
    record["seconds"] = time.perf_counter() - started
    return record


def member_is_done(out: Path) -> bool:
    """A member whose run finished and whose outputs match their manifest."""
    from davinci_fluids.io.rundir import read_manifest

    manifest = read_manifest(out)
    return manifest is not None and manifest.status == "complete" and not manifest.verify(out)


# --------------------------------------------------------------------------------------------
# the sweep


def _client(scheduler: str | None, workers: int | None, size: int):
    """A ``dask.distributed`` client: of the scheduler at ``scheduler`` (or
    ``$DAVINCI_SCHEDULER``), else of a local cluster of single-threaded worker processes."""
    import dask
    from dask.distributed import Client, LocalCluster
    from distributed.utils import get_mp_context

    address = scheduler or os.environ.get(SCHEDULER_ENV)
    if address:
        try:
            return Client(address, timeout="20s")
        except OSError as exc:
            raise ConfigError("--scheduler", f"cannot reach a Dask scheduler at {address} "
                              f"({exc})") from None  # fmt: skip
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    n = min(cores or 1, size) if workers is None else workers
    if n < 1:
        raise ConfigError("--workers", f"must be at least 1, got {n}")
    # workers forked from a server that has imported the package once, instead of each
    # importing NumPy, xarray and the kernels anew (spawn, dask's default: ~3 s a worker);
    # spawn where the platform has no forkserver (Windows)
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    with dask.config.set({"distributed.worker.multiprocessing-method": method}):
        if method == "forkserver":
            get_mp_context().set_forkserver_preload(["distributed", *WORKER_PRELOAD])
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")  # any free port: two clusters never collide  # fmt: skip
    return Client(cluster)


def sweep(
    config: str | os.PathLike | Mapping[str, Any] | None = None,
    vary: Mapping[str, Sequence[Any]] | None = None,
    out_dir: str | os.PathLike = "sweep",
    *,
    mode: str = "product",
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: bool | None = None,
    format: str = "auto",  # noqa: A002 - the CLI's --format
) -> Any:
    """Run a parameter sweep and return its stacked Dataset (also written to ``out_dir``).

    Parameters
    ----------
    config : a TOML path, a config dict (as in TOML) or a Config; not with ``resume``.
    vary : ``{dotted key: [values]}``, e.g. ``{"material.friction": [0.3, 0.5]}``.
    out_dir : the sweep directory (members in ``out_dir/members``).
    mode : ``"product"`` (every combination) or ``"zip"`` (the values in step).
    scheduler : address of a running ``dask.distributed`` scheduler (default
        ``$DAVINCI_SCHEDULER``; neither: a local cluster).
    workers : local worker processes (default: one per core, at most one per member).
    resume : continue the sweep in ``out_dir`` (its own ``sweep.json``): only the members that
        are missing, unfinished or failed run again.
    progress : a progress bar over members (default: when stderr is a terminal).
    format : the stacked product: ``"netcdf"`` (``sweep.nc``, built in memory), ``"zarr"``
        (``sweep.zarr``, written chunk by chunk from the members' files, never all in memory)
        or ``"auto"`` (Zarr when the members together hold more than :data:`ZARR_FROM` bytes).

    Returns
    -------
    xarray.Dataset, the members stacked (:func:`stack_members`); ``attrs["members"]`` holds
    the member table as JSON.
    """
    from davinci_fluids.io.output import atomic_write_text
    from davinci_fluids.io.rundir import RunLock, prepare_directory

    out = Path(out_dir)
    if workers is not None and workers < 1:  # refused before anything on disk is touched
        raise ConfigError("--workers", f"must be at least 1, got {workers}")
    if format not in FORMATS:
        raise ConfigError("--format", f"must be one of {', '.join(FORMATS)}, got {format!r}")
    if resume:
        if config is not None or vary:
            raise ConfigError("--resume", "takes the sweep from DIR/sweep.json; do not pass "
                              "CONFIG or --vary")  # fmt: skip
        if not (out / SWEEP_FILE).is_file():
            raise ConfigError("--resume", f"{out} holds no sweep ({SWEEP_FILE} is missing)")
        spec = SweepSpec.from_json((out / SWEEP_FILE).read_text())
    else:
        if config is None:
            raise ConfigError("CONFIG", "give the base config of the sweep (or --resume DIR)")
        spec = SweepSpec(base_config_text(config), {k: list(v) for k, v in (vary or {}).items()},
                         mode)  # fmt: skip
        _check_member_values(spec)
    prepare_directory(out)
    with RunLock(out):
        if not resume:
            if (out / SWEEP_FILE).exists():
                raise ConfigError("--out", f"{out} holds a sweep already; continue it with "
                                  "--resume or choose another --out")  # fmt: skip
            atomic_write_text(out / SWEEP_FILE, spec.to_json())
        atomic_write_text(out / BASE_FILE, spec.base)  # what every member's --set applies to
        members = spec.members()
        seconds = _previous_seconds(out)
        todo = []
        for m in members:
            if member_is_done(out / MEMBERS_DIR / m.name):  # kept as it is
                m.status, m.seconds = "complete", seconds.get(m.name, m.seconds)
                m.fits, m.arrest = _member_summary(out / MEMBERS_DIR / m.name)
            else:
                todo.append(m)
        if todo:
            _run_members(spec, members, todo, out, scheduler, workers, progress)
        _write_products(spec, members, out, format)
    return _open_result(out)


def _check_member_values(spec: SweepSpec) -> None:
    """Refuse a varied key that no config has (a misspelling would otherwise fail every member
    in the same way); a bad *value* is one member's failure, not the sweep's."""
    from davinci_fluids.io.config import apply_overrides, parse_config

    try:
        parse_config(apply_overrides(tomllib.loads(spec.base), spec.members()[0].overrides()))
    except ConfigError as exc:
        if exc.key in spec.vary and exc.message.startswith("unknown key"):
            raise ConfigError("--vary", str(exc)) from None


def _run_members(spec, members, todo, out, scheduler, workers, progress) -> None:
    from dask.distributed import as_completed

    from davinci_fluids._progress import progress_bar

    client = _client(scheduler, workers, len(todo))
    try:
        futures = {}
        for m in todo:
            future = client.submit(
                run_member, str(out / BASE_FILE), m.overrides(), str(out / MEMBERS_DIR / m.name),
                key=f"davinci-member-{m.name}-{time.time_ns()}", pure=False,
            )  # fmt: skip
            futures[future] = m
        bar = progress_bar(show=progress, total=len(todo), desc="members", unit="run")
        for future in as_completed(futures):
            m = futures[future]
            try:
                record = future.result()
            except Exception as exc:  # noqa: BLE001 - the worker died: the member failed
                record = {"status": "failed", "error": f"worker lost: {type(exc).__name__}: "
                          f"{exc}", "fits": []}  # fmt: skip
            m.take(record)
            bar.update(1)
            bar.set_postfix_str(f"{m.name} {m.status}")
            _write_members(spec, members, out, partial=True)  # the table so far
        bar.close()
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and scheduler is None and not os.environ.get(SCHEDULER_ENV):
            cluster.close()


def _previous_seconds(out: Path) -> dict[str, float]:
    """Each member's wall time in the members.csv of an earlier run of the sweep."""
    path = out / "members.csv"
    if not path.is_file():
        return {}
    with open(path, newline="") as fh:
        return {r["name"]: float(r.get("seconds") or "nan") for r in csv.DictReader(fh)}


def _member_summary(out: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """A member's growth fits and arrest, from its summary.json (none if it has none)."""
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.is_file() else {}
    return summary.get("plugs", []), summary.get("arrest", {})


def _write_csv(path: Path, header: Sequence[str], rows) -> None:
    """A CSV file of ``rows`` (sequences in the header's order; None as an empty cell),
    written atomically."""
    from davinci_fluids.io.output import atomic_write_text

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(["" if v is None else v for v in row] for row in rows)
    atomic_write_text(path, buf.getvalue())


def _write_members(spec: SweepSpec, members: Sequence[Member], out: Path, *, partial=False):
    """members.csv (one row per member; during a run, the members finished so far)."""
    _write_csv(out / "members.csv", ["name", *spec.vary, "status", "error", "seconds", "dir",
                                     *ARREST_COLUMNS],
               ([m.name, *(toml_value(m.values[k]) for k in spec.vary), m.status, m.error,
                 f"{m.seconds:.3f}", f"{MEMBERS_DIR}/{m.name}",
                 *(m.arrest.get(c) for c in ARREST_COLUMNS)]
                for m in members if not (partial and m.status == "missing")))  # fmt: skip


#: members.csv's columns from a member's summary.json ``arrest``
ARREST_COLUMNS = ("state", "rigid_since", "at_rest_since")
#: thresholds.csv's columns after the key and the other keys' values
THRESHOLD_COLUMNS = ("below", "above", "state_below", "state_above", "estimate", "half_width")


def threshold_rows(spec: SweepSpec, members: Sequence[Member]) -> list[dict[str, Any]]:
    """Where the members' final state changes along one varied key: one row per pair of
    neighbouring values of the key (sorted, numbers only) whose complete members, with the
    same values of every other key, end in different states (flowing, rigid, at_rest).

    The threshold lies in [below, above]; ``estimate`` is the midpoint and ``half_width`` the
    bracket's half-width, so refining the values near it refines the threshold. In zip mode
    the keys change together: the pairs are taken along each key with the others ignored.
    A state is the one at ``t_end``: a flow that would arrest later counts as flowing.
    """
    rows = []
    for key in spec.vary:
        others = [k for k in spec.vary if k != key] if spec.mode == "product" else []
        groups: dict[tuple, list[Member]] = {}
        for m in members:
            value = m.values[key]
            if m.status != "complete" or not m.arrest.get("state"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                continue
            groups.setdefault(tuple(toml_value(m.values[k]) for k in others), []).append(m)
        for group in groups.values():
            group.sort(key=lambda m: m.values[key])
            fixed = {k: group[0].values[k] for k in others}
            for a, b in itertools.pairwise(group):
                if a.arrest["state"] == b.arrest["state"] or a.values[key] == b.values[key]:
                    continue
                lo, hi = float(a.values[key]), float(b.values[key])
                rows.append({
                    "key": key, "others": fixed,
                    "below": lo, "above": hi, "state_below": a.arrest["state"],
                    "state_above": b.arrest["state"], "estimate": 0.5 * (lo + hi),
                    "half_width": 0.5 * (hi - lo),
                })  # fmt: skip
    return rows


#: the columns of fits.csv after the member's values (keys of summary.json's plug fits)
FIT_COLUMNS = ("plug_id", "kind", "seed", "origin", "size", "fit_prefactor", "fit_prefactor_error",
               "fit_exponent", "fit_exponent_error", "fit_points", "fit_time_range", "window_end",
               "analytic_prefactor", "analytic_exponent", "prefactor_at_analytic_exponent",
               "law_status")  # fmt: skip


def fit_rows(spec: SweepSpec, members: Sequence[Member]) -> list[dict[str, Any]]:
    """One dict per fitted plug of every member: the member's name and values, then the fit."""
    return [{"name": m.name, **m.values, **{c: fit.get(c) for c in FIT_COLUMNS}}
            for m in members for fit in m.fits]  # fmt: skip


def _write_products(spec: SweepSpec, members: list[Member], out: Path, fmt: str) -> None:
    """members.csv, fits.csv, thresholds.csv, sweep.nc (or sweep.zarr) and sweep_fits.png
    (each atomically); ``fmt`` as :func:`sweep`'s ``format``."""
    import shutil

    from davinci_fluids.io.output import atomic_write, write_netcdf, write_zarr
    from davinci_fluids.plotting.sweep import plot_sweep_fits

    _write_members(spec, members, out)
    rows = fit_rows(spec, members)
    header = ["name", *spec.vary, *FIT_COLUMNS]
    _write_csv(out / "fits.csv", header, ([r[c] for c in header] for r in rows))
    thresholds = threshold_rows(spec, members)
    _write_csv(out / "thresholds.csv", ["key", "others", *THRESHOLD_COLUMNS],
               ([t["key"], json.dumps(t["others"]), *(t[c] for c in THRESHOLD_COLUMNS)]
                for t in thresholds))  # fmt: skip
    zarr = fmt == "zarr" or (fmt == "auto" and _stacked_bytes(members, out) > ZARR_FROM)
    stacked = stack_members(spec, members, out, lazy=zarr)
    stacked.attrs["thresholds"] = json.dumps(thresholds)
    if zarr:
        write_zarr(stacked, out / ZARR_PRODUCT)
        (out / NETCDF_PRODUCT).unlink(missing_ok=True)  # an earlier, smaller state's product
    else:
        write_netcdf(stacked, out / NETCDF_PRODUCT)
        if (out / ZARR_PRODUCT).exists():
            shutil.rmtree(out / ZARR_PRODUCT)
    figure = out / "sweep_fits.png"
    fig = plot_sweep_fits(rows, list(spec.vary))
    if fig is not None:
        atomic_write(figure, lambda p: fig.savefig(p, dpi=120))
    elif figure.exists():
        figure.unlink()  # a stale figure of an earlier state of the sweep


def _coordinate(value: Any) -> Any:
    """A varied value as a coordinate label (a list such as cells = [32, 32] as its text)."""
    return value if isinstance(value, int | float | str | bool) else toml_value(value)


#: the variables a sweep adds to its members' data
MEMBER_VARS = {
    "member_config": "member effective config (TOML)",
    "member_summary": "member summary.json (JSON: growth fits, arrest, certificates)",
    "member_status": "member status (complete, or the error)",
    "member_name": "member run directory under members/",
}


def stack_members(spec: SweepSpec, members: Sequence[Member], out: Path, *, lazy: bool = False):
    """Every finished member's result.nc along one dimension per varied key (``member`` in zip
    mode).  The plug tables align on their plug ids (the ``plug`` coordinate); a dimension
    without a coordinate (an older file's ``plug_record``) is padded to the longest member;
    values a member lacks are NaN.  Each member's config text,
    summary and status are the variables ``member_config``, ``member_summary`` and
    ``member_status``.  ``lazy``: the members' files are opened with dask (chunk by chunk, as
    the Zarr store is written), not read into memory."""
    import numpy as np
    import xarray as xr

    loaded = {}
    for m in members:
        path = out / MEMBERS_DIR / m.name / "result.nc"
        if m.status == "complete" and m.data is not None:
            loaded[m.name] = m.data
        elif m.status == "complete" and path.is_file():
            loaded[m.name] = (xr.open_dataset(path, engine="h5netcdf", chunks={}) if lazy
                              else xr.load_dataset(path, engine="h5netcdf"))  # fmt: skip
    taken = {str(n) for ds in loaded.values() for n in ds.variables} | {*MEMBER_VARS, "member"}
    dims = spec.dims(taken)
    parts, padded = [], set()
    for m in members:
        if m.name not in loaded:
            ds = xr.Dataset()
        else:
            ds = loaded[m.name]
            for dim in ds.dims:
                if dim not in ds.coords:  # pad by position: give it an index to align on
                    ds = ds.assign_coords({dim: np.arange(ds.sizes[dim])})
                    padded.add(dim)
            ds["member_config"] = ds.attrs.get("config", "")
            ds["member_summary"] = ds.attrs.get("summary", "")
        ds["member_status"] = m.status if m.status == "complete" else f"{m.status}: {m.error}"
        ds["member_name"] = m.name
        parts.append(ds.expand_dims(member=1).assign_coords(
            {dims[k]: ("member", [_coordinate(m.values[k])]) for k in spec.vary}))  # fmt: skip
    stacked = xr.concat(parts, dim="member", join="outer", combine_attrs="drop_conflicts",
                        data_vars="all", coords="different", compat="equals")  # fmt: skip
    stacked = stacked.drop_vars(sorted(padded))  # the positional indexes added for padding
    for variable in stacked.variables.values():
        variable.encoding = {}  # the members' on-disk types: a mask padded with NaN is float now
    if spec.mode == "product" and len(spec.vary) == 1:  # one key: its values are the index
        stacked = stacked.swap_dims(member=dims[next(iter(spec.vary))])
    elif spec.mode == "product":
        stacked = stacked.set_index(member=[dims[k] for k in spec.vary]).unstack("member")
        stacked = stacked.reindex({dims[k]: [_coordinate(v) for v in spec.vary[k]]
                                   for k in spec.vary})  # fmt: skip
    sweep_dims = [dims[k] for k in spec.vary] if spec.mode == "product" else ["member"]
    stacked = stacked.transpose(*sweep_dims, ...)  # the varied keys first: ds.sel(friction=...)
    for key, dim in dims.items():
        stacked[dim].attrs.update(key=key, long_name=f"varied {key}")
    stacked.attrs.update(
        sweep_mode=spec.mode, sweep_keys=json.dumps(list(spec.vary)), base_config=spec.base,
        members=json.dumps([{"name": m.name, **{k: _coordinate(v) for k, v in m.values.items()},
                             "status": m.status, "error": m.error,
                             "state": m.arrest.get("state")} for m in members]),
    )  # fmt: skip
    for name, long_name in MEMBER_VARS.items():
        if name in stacked:  # (no member_config where no member finished)
            stacked[name] = stacked[name].fillna("").astype(str)
            stacked[name].attrs.update(long_name=long_name, units="1")
    return stacked


def _open_result(out: Path):
    import xarray as xr

    if (out / ZARR_PRODUCT).exists():  # a large sweep: opened lazily, read on demand
        return xr.open_zarr(out / ZARR_PRODUCT)
    return xr.load_dataset(out / NETCDF_PRODUCT, engine="h5netcdf")


def _stacked_bytes(members: Sequence[Member], out: Path) -> int:
    """The in-memory size of the stacked members (before padding): each member's from its
    record, or from its file's metadata (a member kept from an earlier run of the sweep)."""
    import xarray as xr

    total = 0
    for m in members:
        path = out / MEMBERS_DIR / m.name / "result.nc"
        if m.status != "complete":
            continue
        if m.nbytes is None and path.is_file():
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                m.nbytes = int(ds.nbytes)
        total += m.nbytes or 0
    return total


__all__ = ["Member", "SweepSpec", "parse_vary", "run_member", "stack_members", "sweep"]
