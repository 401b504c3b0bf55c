"""Content-addressed result files: ``RESULTS_DIR/<h[:2]>/<h>/<artifact>``.

Only a SHA-256 content hash (checked to be 64 hex digits) and a fixed artifact name (a key of
:data:`ARTIFACTS`) ever reach a filesystem path, never a request value. Which artifacts a result
has depends on its level (:func:`artifacts_for`): 0D levels the Wiggers and PV-loop PNGs and the
HDF5 file; levels with the ``wss_leaflets`` output also ``leaflet_wss.png``, rendered from the HDF5
file after it is written. An image that could not be rendered leaves ``<file>.error`` with the
reason instead (the solved result stays). Every file is written to a temporary name in the same
folder and moved into place with ``os.replace``, so readers see a whole file or none, and a task
that runs twice writes the same bytes to the same place.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

#: Every artifact name a result can have (the allow-list: key -> file name in the result folder).
ARTIFACTS = {
    "hdf5": "result.h5",
    "wiggers": "wiggers.png",
    "pv_loop": "pv-loop.png",
    "leaflet_wss": "leaflet_wss.png",
    "aorta_wss": "aorta_wss.png",
    "plane_velocity": "plane_velocity.png",
    "plane_pressure": "plane_pressure.png",
    "potential": "potential.png",
}
#: What every result has (0D levels have exactly these; the 3D levels' driver beat gives the plots).
BASE_ARTIFACTS = ("wiggers", "pv_loop", "hdf5")
#: Artifacts a level has when it produces an output (``solver.fidelity`` output name -> artifacts).
OUTPUT_ARTIFACTS = {"wss_leaflets": ("leaflet_wss",), "wss_aorta": ("aorta_wss",),
                    "velocity_field": ("plane_velocity", "plane_pressure"),
                    "transmembrane_potential": ("potential",)}
#: Suffix of the file that records why an artifact could not be made (``<file>.error``).
ERROR_SUFFIX = ".error"
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def result_dir(results_dir: Path, content_hash: str) -> Path:
    if not _HEX64.match(content_hash):
        raise ValueError("content hash must be 64 lowercase hex digits")
    return Path(results_dir) / content_hash[:2] / content_hash


def artifacts_for(fidelity: str | None) -> tuple[str, ...]:
    """The artifacts a result of ``fidelity`` has: the base ones, plus the images of its 3D outputs.

    An unknown (or ``None``) level has the base artifacts only.
    """
    if fidelity is None:
        return BASE_ARTIFACTS
    from solver import fidelity as levels

    level = levels.REGISTRY.get(fidelity)
    outputs = level.outputs if level is not None else frozenset()
    extra = [a for out, arts in OUTPUT_ARTIFACTS.items() if out in outputs for a in arts]
    return BASE_ARTIFACTS + tuple(extra)


def checkpoint_path(results_dir: Path, content_hash: str) -> Path:
    """Where a long run of ``content_hash`` keeps its checkpoint (``<results>/checkpoints/<hash>.npz``,
    outside the result's own folder, so an unfinished run never looks complete); the level creates
    it, the worker removes it once the result is written."""
    result_dir(results_dir, content_hash)  # the same check of the hash
    return Path(results_dir) / "checkpoints" / f"{content_hash}.npz"


def artifact_path(results_dir: Path, content_hash: str, artifact: str) -> Path:
    return result_dir(results_dir, content_hash) / ARTIFACTS[artifact]


def error_path(results_dir: Path, content_hash: str, artifact: str) -> Path:
    """Where the reason an artifact could not be made is recorded (plain text)."""
    return result_dir(results_dir, content_hash) / (ARTIFACTS[artifact] + ERROR_SUFFIX)


def record_error(results_dir: Path, content_hash: str, artifact: str, message: str) -> None:
    """Record (atomically) why ``artifact`` is missing; the artifact route reports it."""
    final = error_path(results_dir, content_hash, artifact)
    write_atomically(final, lambda p: Path(p).write_text(message[:2000], encoding="utf-8"))


def recorded_error(results_dir: Path, content_hash: str, artifact: str) -> str | None:
    """The recorded reason ``artifact`` is missing, or None."""
    p = error_path(results_dir, content_hash, artifact)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None


def write_atomically(final: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` for a temporary file beside ``final`` (same suffix), then rename it."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.stem}.tmp-{os.getpid()}{final.suffix}")
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def complete(results_dir: Path, content_hash: str, fidelity: str | None = None) -> bool:
    """True when every artifact of a ``fidelity`` result exists (:func:`artifacts_for`).

    Without ``fidelity``: the base artifacts (the solved result; its HDF5 file is written last of
    them, and a 3D level's images are rendered from it afterwards).
    """
    return all(artifact_path(results_dir, content_hash, a).is_file() for a in artifacts_for(fidelity))
