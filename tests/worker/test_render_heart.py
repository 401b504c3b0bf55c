"""The left heart's pictures (aortic and leaflet WSS, symmetry-plane velocity and pressure, potential
snapshots) rendered off-screen from a result's ``/fields`` in a fresh process (as a worker child), through
the worker's renderers (``worker.execute.RENDERERS``: a left-heart file gets the five-leaflet map)."""

from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from PIL import Image

from api.settings import Settings
from solver.case import Case
from solver.coupling.heart_run import run_heart
from solver.coupling.heart_scene import HeartSceneParameters
from solver.coupling.heart_snapshot import HeartSnapshot
from solver.output.heart_fields import heart_fields_writer
from tests.service_fixtures import ROOT
from worker import runtime
from worker.render import check_offscreen

ARTIFACTS = ("leaflet_wss", "aorta_wss", "plane_velocity", "plane_pressure", "potential")


def test_heart_pictures_render_offscreen(tmp_path):
    settings = Settings()
    probe = check_offscreen(settings)
    if not probe["ok"]:  # the same probe the worker reports to /readyz
        pytest.skip(f"no off-screen rendering with backend {probe['backend']}: {probe['detail']}")
    ob = HeartSnapshot(t_from_s=0.0, potential_after_his_ms=(-159.0, -157.0))
    run_heart(Case(severity="moderate"), beats=0.003, params=HeartSceneParameters(spacing_mm=3.5),
              chunk_s=0.0015, observers=[ob])
    h5 = tmp_path / "r.h5"
    with h5py.File(h5, "w") as f:
        heart_fields_writer(ob.fields())(f.create_group("fields"))
    env = {**os.environ, **runtime.worker_env(settings), "PYTHONPATH": str(ROOT)}
    code = ("import sys; from worker.execute import RENDERERS\n"
            "for art in sys.argv[2:]: RENDERERS[art](sys.argv[1], f'{sys.argv[1]}.{art}.png')")
    out = subprocess.run([sys.executable, "-c", code, str(h5), *ARTIFACTS], env=env, capture_output=True,
                         text=True, timeout=180, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    sizes = {}
    for art in ARTIFACTS:
        img = np.asarray(Image.open(f"{h5}.{art}.png").convert("RGB")).astype(int)
        sizes[art] = img.shape[:2]
        # the surfaces and the plane are drawn in colour, not only the background, the grey and the text
        coloured = (img.max(axis=2) - img.min(axis=2)) > 60
        assert coloured.mean() > 0.02, art
    assert sizes["potential"] == (420, 600)  # two snapshots side by side, 300 x 420 each
    assert not list(tmp_path.glob("*.tmp-*"))
    if os.environ.get("FSEI_KEEP_HEART_PNG"):
        import shutil

        for art in ARTIFACTS:
            shutil.copy(f"{h5}.{art}.png", os.path.join(os.environ["FSEI_KEEP_HEART_PNG"], f"{art}.png"))
