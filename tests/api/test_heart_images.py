"""The left heart's picture routes (``api.routes.results.HEART_IMAGES``) through the real service: listed in
the OpenAPI schema, a 404 that names the level for a result whose level has no such picture, and nothing for
another key's simulation. (A left-heart job is a beat of 20 minutes: its pictures themselves are
tests/worker/test_render_heart.py's.)"""

from __future__ import annotations

import httpx

from api.routes.results import HEART_IMAGES
from tests.service_fixtures import TERMINAL, wait_state


def test_heart_picture_routes_404_for_levels_without_them(stack, client, other_key):
    spec = httpx.get(stack.url + "/openapi.json").json()
    for _, (filename, _what) in HEART_IMAGES.items():
        assert f"/v1/simulations/{{sim_id}}/{filename}" in spec["paths"]
    r = client.post("/v1/simulations", json={"case": {"severity": "mild"}, "fidelity": "0d"})
    assert r.status_code in (200, 202), r.text
    sim_id = r.json()["id"]
    assert wait_state(client, sim_id, TERMINAL, 60)["state"] == "succeeded"
    for filename, what in HEART_IMAGES.values():
        r = client.get(f"/v1/simulations/{sim_id}/{filename}")
        assert r.status_code == 404, (filename, r.text)
        assert f"ran 0d, which has no {what}" in r.json()["detail"]
    with stack.client(other_key) as other:
        for filename, _what in HEART_IMAGES.values():
            assert other.get(f"/v1/simulations/{sim_id}/{filename}").status_code == 404
