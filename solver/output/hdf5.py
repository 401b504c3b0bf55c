"""Write and read result files in the layout of :mod:`solver.output.schema`."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from solver import fidelity
from solver.output import schema as S
from solver.result import SimulationResult


def _check_finite(result: SimulationResult) -> None:
    for k, v in result.metrics.items():
        if not np.isfinite(v):
            raise ValueError(f"refusing to write a result with non-finite metric {k}")
    for k, arr in result.timeseries.items():
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"refusing to write a result with non-finite time series {k}")


def write_result(result: SimulationResult, path: str | os.PathLike) -> Path:
    """Write ``result`` to ``path`` atomically (temporary file in the same folder, then rename).

    Refuses non-finite numbers: no NaN ever reaches a result file.
    """
    _check_finite(result)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".h5", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["schema_version"] = S.SCHEMA_VERSION
            f.attrs["fidelity"] = result.fidelity
            f.attrs["model"] = result.model
            f.attrs["solver_version"] = result.solver_version
            f.attrs["case_hash"] = fidelity.address(result.case, result.fidelity, result.solver_version)
            f.attrs["summary_json"] = json.dumps(result.summary())
            g = f.create_group(S.GROUP_INPUTS)
            for k, v in result.case.to_dict().items():
                g.attrs[k] = S.NONE if v is None else v
            g = f.create_group(S.GROUP_TIMESERIES)
            for k, arr in result.timeseries.items():
                d = g.create_dataset(k, data=np.asarray(arr, dtype=np.float64), compression="gzip",
                                     compression_opts=4, shuffle=True)
                d.attrs["units"] = S.units_of(k)
            g = f.create_group(S.GROUP_METRICS)
            for k, v in result.metrics.items():
                g.attrs[k] = float(v)
            f.create_group(S.GROUP_GRADES).attrs["json"] = json.dumps(result.grades)
            g = f.create_group(S.GROUP_EVENTS)
            for k, v in result.events.items():
                g.attrs[k] = float(v)
            g = f.create_group(S.GROUP_CONVERGENCE)
            for k, v in result.convergence.items():
                g.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
            f.create_group(S.GROUP_PROVENANCE).attrs["json"] = json.dumps(result.provenance)
            writer = result.fields.get("_writer") if result.fields else None
            if writer is not None:
                writer(f.create_group(S.GROUP_FIELDS))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_result(path: str | os.PathLike) -> dict[str, Any]:
    """Read a result file: ``{"summary": {...}, "timeseries": {...}}``.

    ``summary`` has the keys of :meth:`SimulationResult.summary` plus ``case_hash``.
    """
    with h5py.File(path, "r") as f:
        version = int(f.attrs["schema_version"])
        if version != S.SCHEMA_VERSION:
            raise ValueError(f"result schema version {version}, this code reads {S.SCHEMA_VERSION}")
        ts = {k: f[S.GROUP_TIMESERIES][k][()] for k in f[S.GROUP_TIMESERIES]}
        summary = json.loads(f.attrs["summary_json"])
        summary["case_hash"] = str(f.attrs["case_hash"])
    return {"summary": summary, "timeseries": ts}
