"""The coupled left heart through the job service: a 3d-coarse job reports its progress, checkpoints,
and after its worker is killed a new worker resumes it from the checkpoint instead of from rest.

Slow (several minutes: the scene's build and the first checkpoint, a minute of wall time in); run with
``pytest -m slow tests/worker/test_heart_job.py``."""

from __future__ import annotations

import signal

import pytest

from tests.service_fixtures import TERMINAL, wait_for, wait_state


@pytest.mark.slow
def test_a_heart_job_checkpoints_and_a_new_worker_resumes_it_after_kill_9(new_stack):
    s = new_stack()
    w0 = s.start_worker("w0")
    s.start_api()
    with s.client(s.create_key()) as c:
        r = c.post("/v1/simulations", json={"case": {"severity": "normal"}, "fidelity": "3d-coarse"})
        assert r.status_code == 202, r.text
        sim = r.json()["id"]
        checkpoints = s.tmp / "results" / "checkpoints"
        wait_for(lambda: any(checkpoints.glob("*.npz")), 900, "the heart job's first checkpoint")
        at_checkpoint = c.get(f"/v1/simulations/{sim}").json()["progress"]["fraction"]
        # a minute of wall time into two beats: past the first 10 ms chunk (fraction 0.005) by far
        assert at_checkpoint > 0.01, at_checkpoint
        s.kill_worker(w0, signal.SIGKILL)
        s.start_worker("w1")
        doc = wait_for(lambda: ((d := c.get(f"/v1/simulations/{sim}").json())["attempts"] == 2
                                and d["state"] == "running" and d["progress"]["fraction"] > 0 and d),
                       900, "the job to run again")
        # its first progress after the restart is where the checkpoint left it, not a run from rest
        assert doc["progress"]["fraction"] >= 0.8 * at_checkpoint, (doc["progress"], at_checkpoint)
        assert c.delete(f"/v1/simulations/{sim}").status_code in (200, 202)
        assert wait_state(c, sim, TERMINAL, 120)["state"] == "canceled"
