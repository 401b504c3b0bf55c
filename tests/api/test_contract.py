"""The REST contract against a live service: dedup, idempotency, auth isolation, validation."""

from __future__ import annotations

import json
import time

import httpx
import pytest

import solver
from solver import fidelity
from solver.case import Case
from tests.service_fixtures import TERMINAL, wait_state

PROBLEM = "application/problem+json"


def _problem(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM), r.headers
    doc = r.json()
    assert doc["status"] == status and doc["title"]
    assert "Traceback" not in r.text
    return doc


def test_submit_returns_202_with_location(client):
    r = client.post("/v1/simulations", json={"case": {"severity": "moderate", "heart_rate_bpm": 71}})
    assert r.status_code == 202, r.text
    doc = r.json()
    assert r.headers["location"] == f"/v1/simulations/{doc['id']}"
    assert doc["state"] in {"queued", "running", "succeeded"}
    assert doc["fidelity"] == "0d" and len(doc["content_hash"]) == 64
    case = Case(severity="moderate", heart_rate_bpm=71)
    assert doc["content_hash"] == fidelity.address(case, "0d", solver.__version__)  # + model fingerprint
    assert set(doc["progress"]) == {"fraction", "stage", "eta_s"}


def test_identical_request_returns_existing_simulation(client):
    body = {"case": {"severity": "mild", "heart_rate_bpm": 77}, "fidelity": "0d"}
    first = client.post("/v1/simulations", json=body)
    assert first.status_code == 202
    again = client.post("/v1/simulations", json=body)
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    # The same physics spelled differently (severity 'mild' is blocked fraction 0.30) dedups too.
    spelled = client.post("/v1/simulations", json={"case": {"blocked_fraction": 0.3, "heart_rate_bpm": 77}})
    assert spelled.status_code == 200 and spelled.json()["id"] == first.json()["id"]
    # A different fidelity or case is a different simulation.
    other = client.post("/v1/simulations", json={"case": {"severity": "mild", "heart_rate_bpm": 78}})
    assert other.status_code == 202 and other.json()["id"] != first.json()["id"]


def test_idempotency_key(client):
    body = {"case": {"severity": "severe", "heart_rate_bpm": 64}}
    a = client.post("/v1/simulations", json=body, headers={"Idempotency-Key": "k-1"})
    b = client.post("/v1/simulations", json=body, headers={"Idempotency-Key": "k-1"})
    assert a.status_code == 202 and b.status_code == 200 and a.json()["id"] == b.json()["id"]
    c = client.post(
        "/v1/simulations", json={"case": {"severity": "normal"}}, headers={"Idempotency-Key": "k-1"}
    )
    doc = _problem(c, 422)
    assert doc["errors"][0]["field"] == "Idempotency-Key"


def test_auth_required_and_isolated(stack, client, other_key):
    sim = client.post("/v1/simulations", json={"case": {"severity": "normal", "heart_rate_bpm": 66}}).json()
    with stack.client() as anon:
        _problem(anon.get(f"/v1/simulations/{sim['id']}"), 401)
        _problem(anon.get("/v1/simulations"), 401)
    with stack.client("fsei_not-a-real-key") as bad:
        _problem(bad.post("/v1/simulations", json={"case": {}}), 401)
    with stack.client(other_key) as bob:
        for path in ("", "/metrics", "/timeseries", "/wiggers.png", "/pv-loop.png", "/result.h5", "/events"):
            _problem(bob.get(f"/v1/simulations/{sim['id']}{path}"), 404)
        _problem(bob.delete(f"/v1/simulations/{sim['id']}"), 404)
        assert all(item["id"] != sim["id"] for item in bob.get("/v1/simulations").json()["items"])
        # Bob submitting the same case gets his own simulation (the result file is shared).
        mine = bob.post("/v1/simulations", json={"case": {"severity": "normal", "heart_rate_bpm": 66}}).json()
        assert mine["id"] != sim["id"] and mine["content_hash"] == sim["content_hash"]


@pytest.mark.parametrize(
    "case, field, allowed",
    [
        ({"heart_rate_bpm": 400}, "case.heart_rate_bpm", {"minimum": 30.0, "maximum": 220.0}),
        ({"stiffness_scale": 0}, "case.stiffness_scale", {"minimum": 0.1, "maximum": 100.0}),
        ({"blocked_fraction": -0.1}, "case.blocked_fraction", {"minimum": 0.0, "maximum": 0.95}),
        (
            {"systemic_resistance_mmHg_s_per_mL": 50},
            "case.systemic_resistance_mmHg_s_per_mL",
            {"minimum": 0.3, "maximum": 5.0},
        ),
    ],
)
def test_out_of_range_names_field_and_range(client, case, field, allowed):
    doc = _problem(client.post("/v1/simulations", json={"case": case}), 422)
    err = next(e for e in doc["errors"] if e["field"] == field)
    assert err["allowed"] == allowed
    assert field in doc["detail"]


#: Bodies a submission refuses, with the field its problem document names.
BAD_BODIES = [
    ({"case": {"severity": "severe", "blocked_fraction": 0.3}}, "case.blocked_fraction"),
    ({"case": {"severity": "normal", "ava_cm2": 0.6}}, "case.ava_cm2"),
    ({"case": {"ava_cm2": 3.5}}, "case.ava_cm2"),
    ({"case": {"severity": "bad"}}, "case.severity"),
    ({"case": {"heart_rate": 60}}, "case.heart_rate"),
    ({"case": {}, "fidelity": "0d", "scene": {"outputs": ["tpd"]}}, "fidelity"),
    ({"case": {}, "fidelity": "3d-made-up"}, "fidelity"),
    ({"case": {}, "scene": {"outputs": ["activation_map"]}}, "scene.outputs"),
    ({"case": {}, "scene": {"outputs": ["tpd"], "accuracy": {"jet_velocity": 0.1}}}, "scene.accuracy"),
    ({"case": {}, "scene": {"outputs": ["tpd"], "accuracy": {"tpd": 0.01}}}, "scene.accuracy"),
]


@pytest.mark.parametrize("body, field", BAD_BODIES)
def test_contradictory_or_invalid_inputs(client, body, field):
    doc = _problem(client.post("/v1/simulations", json=body), 422)
    assert any(e["field"] == field for e in doc["errors"]), doc
    assert doc["detail"]


def test_scene_picks_cheapest_level(client):
    r = client.post(
        "/v1/simulations",
        json={
            "case": {"severity": "moderate", "heart_rate_bpm": 59},
            "scene": {"outputs": ["wiggers", "tpd", "jet_velocity"]},
        },
    )
    assert r.status_code == 202, r.text
    doc = r.json()
    assert doc["fidelity"] == "0d" and doc["scene"]["outputs"] == ["wiggers", "tpd", "jet_velocity"]
    assert "cheapest" in doc["scene"]["reason"]


def test_bounded_request_size(client):
    r = client.post(
        "/v1/simulations", content=b"{" + b" " * 300_000 + b"}", headers={"content-type": "application/json"}
    )
    _problem(r, 413)


def test_malformed_json_is_problem(client):
    _problem(
        client.post("/v1/simulations", content=b"{not json", headers={"content-type": "application/json"}),
        422,
    )


def test_unknown_simulation_404(client):
    _problem(client.get("/v1/simulations/sim_doesnotexist"), 404)


def test_results_before_success_are_409(client):
    sim = client.post(
        "/v1/simulations", json={"case": {"severity": "severe"}, "fidelity": "test-diverge"}
    ).json()
    wait_state(client, sim["id"], TERMINAL, 60)
    _problem(client.get(f"/v1/simulations/{sim['id']}/metrics"), 409)


def test_list_pagination_and_filters(client):
    for hr in (101, 102, 103, 104, 105):
        assert client.post("/v1/simulations", json={"case": {"heart_rate_bpm": hr}}).status_code == 202
    seen, cursor = [], None
    for _ in range(50):
        params = {"limit": 2, **({"cursor": cursor} if cursor else {})}
        page = client.get("/v1/simulations", params=params).json()
        seen += [i["id"] for i in page["items"]]
        cursor = page["next_cursor"]
        if not cursor:
            break
    assert len(seen) == len(set(seen)) >= 5
    everything = client.get("/v1/simulations", params={"limit": 200}).json()["items"]
    assert [i["id"] for i in everything] == seen
    fid = client.get("/v1/simulations", params={"fidelity": "test-diverge"}).json()["items"]
    assert all(i["fidelity"] == "test-diverge" for i in fid)
    _problem(client.get("/v1/simulations", params={"limit": 0}), 422)
    _problem(client.get("/v1/simulations", params={"cursor": "!!"}), 422)


def test_fidelities_are_measured_or_say_so(stack):
    doc = httpx.get(stack.url + "/v1/fidelities").json()
    zero = next(i for i in doc["items"] if i["name"] == "0d")
    if zero["measured"] is None:
        assert zero["measurement_status"] == "not yet measured"
    else:
        assert zero["measurement_status"] == "measured"


def test_health_and_readiness(stack):
    assert httpx.get(stack.url + "/healthz").json()["status"] == "ok"
    stack.wait_ready()
    doc = httpx.get(stack.url + "/readyz").json()
    assert doc["ready"] and set(doc["checks"]) == {"database", "redis", "worker", "renderer"}


def test_openapi_and_docs(stack):
    spec = httpx.get(stack.url + "/openapi.json").json()
    assert "/v1/simulations" in spec["paths"]
    assert httpx.get(stack.url + "/docs").status_code == 200


# --- plan preview ------------------------------------------------------------------------------
def test_plan_preview_is_the_submissions_choice_without_a_job(stack, client):
    newest = client.get("/v1/simulations", params={"limit": 1}).json()["items"]
    levels = {i["name"]: i for i in httpx.get(stack.url + "/v1/fidelities").json()["items"]}
    scene = {"outputs": ["wiggers", "tpd", "jet_velocity"]}
    r = client.post(
        "/v1/plans", json={"case": {"severity": "moderate", "heart_rate_bpm": 93}, "scene": scene}
    )
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["fidelity"] == "0d" and plan["chosen_by"] == "planner"
    assert "cheapest" in plan["reason"] and plan["scene"]["outputs"] == scene["outputs"]
    assert plan["level"] == levels["0d"]  # name, description, outputs, measured cost and accuracy
    assert set(plan["scene"]["expected_relative_error"]) == set(scene["outputs"])
    by_name = client.post("/v1/plans", json={"fidelity": "0d-reference"}).json()
    assert by_name["fidelity"] == "0d-reference" and by_name["chosen_by"] == "request"
    assert by_name["scene"] is None and by_name["level"]["name"] == "0d-reference"
    default = client.post("/v1/plans", json={}).json()
    assert default["fidelity"] == "0d" and default["chosen_by"] == "default"
    # No job was created: the list is unchanged.
    assert client.get("/v1/simulations", params={"limit": 1}).json()["items"] == newest
    # The same reason as the submission that follows it.
    sub = client.post(
        "/v1/simulations", json={"case": {"severity": "moderate", "heart_rate_bpm": 93}, "scene": scene}
    ).json()
    assert sub["fidelity"] == plan["fidelity"] and sub["scene"]["reason"] == plan["reason"]
    with stack.client() as anon:
        _problem(anon.post("/v1/plans", json={}), 401)


def test_plan_preview_refuses_what_a_submission_refuses(client):
    def without_instance(doc):
        return {k: v for k, v in doc.items() if k != "instance"}

    for body, field in BAD_BODIES:
        plan = _problem(client.post("/v1/plans", json=body), 422)
        sub = _problem(client.post("/v1/simulations", json=body), 422)
        assert without_instance(plan) == without_instance(sub), body
        assert any(e["field"] == field for e in plan["errors"]), plan
        assert plan["instance"] == "/v1/plans"
    _problem(client.post("/v1/plans", json={"fidelity": "0d", "extra": 1}), 422)


# --- campaign list -----------------------------------------------------------------------------
def test_campaign_list_paginates_the_callers_campaigns_only(stack, client, other_key):
    made = []
    for hr in (61, 62, 63):
        r = client.post("/v1/campaigns", json={"name": f"list {hr}", "cases": [{"heart_rate_bpm": hr}]})
        assert r.status_code == 202, r.text
        made.append(r.json()["id"])
    with stack.client(other_key) as bob:
        theirs = bob.post("/v1/campaigns", json={"name": "bob's", "cases": [{"heart_rate_bpm": 61}]}).json()
        assert all(c["id"] not in made for c in bob.get("/v1/campaigns").json()["items"])
    seen, cursor = [], None
    for _ in range(50):
        page = client.get(
            "/v1/campaigns", params={"limit": 2, **({"cursor": cursor} if cursor else {})}
        ).json()
        assert len(page["items"]) <= 2
        seen += page["items"]
        cursor = page["next_cursor"]
        if not cursor:
            break
    ids = [c["id"] for c in seen]
    assert len(ids) == len(set(ids)) and theirs["id"] not in ids
    assert [i for i in ids if i in made] == made[::-1]  # newest first
    first = next(c for c in seen if c["id"] == made[-1])
    assert first["name"] == "list 63" and first["fidelity"] == "0d" and first["progress"]["total"] == 1
    assert first["links"] == {
        "self": f"/v1/campaigns/{made[-1]}",
        "table_csv": f"/v1/campaigns/{made[-1]}/table.csv",
    }
    assert "points" not in first
    done = client.get(f"/v1/campaigns/{made[0]}").json()
    listed = next(c for c in seen if c["id"] == made[0])
    assert listed["progress"]["total"] == done["progress"]["total"]
    _problem(client.get("/v1/campaigns", params={"limit": 201}), 422)
    _problem(client.get("/v1/campaigns", params={"cursor": "!!"}), 422)
    with stack.client() as anon:
        _problem(anon.get("/v1/campaigns"), 401)


# --- compression and the event stream ----------------------------------------------------------
def test_gzip_for_large_responses_only(stack, client):
    big = httpx.get(stack.url + "/openapi.json", headers={"Accept-Encoding": "gzip"})
    assert big.headers["content-encoding"] == "gzip" and "accept-encoding" in big.headers["vary"].lower()
    assert int(big.headers["content-length"]) < len(big.content) / 3  # httpx decoded it
    assert "/v1/plans" in big.json()["paths"] and "/v1/campaigns" in big.json()["paths"]
    plain = httpx.get(stack.url + "/openapi.json", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and plain.json() == big.json()
    small = httpx.get(stack.url + "/healthz", headers={"Accept-Encoding": "gzip"})
    assert "content-encoding" not in small.headers  # under 1 KB: as it is


def test_event_stream_is_not_gzipped_and_streams_promptly(client):
    sim = client.post(
        "/v1/simulations", json={"case": {"severity": "mild", "heart_rate_bpm": 131}, "fidelity": "test-slow"}
    ).json()
    arrivals: list[tuple[float, str, str]] = []
    t0 = time.monotonic()
    try:
        with client.stream(
            "GET", f"/v1/simulations/{sim['id']}/events", headers={"Accept-Encoding": "gzip"}, timeout=60
        ) as r:
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
            assert "content-encoding" not in r.headers
            kind = ""
            for line in r.iter_lines():
                if line.startswith("event:"):
                    kind = line.split(":", 1)[1].strip()
                elif line.startswith("data:"):
                    doc = json.loads(line[5:])
                    arrivals.append((time.monotonic() - t0, kind, doc["state"]))
                    running = [a for a in arrivals if a[2] == "running"]
                    if len(running) >= 3 and running[-1][0] - running[0][0] >= 0.3:
                        break
    finally:
        client.delete(f"/v1/simulations/{sim['id']}")
    assert arrivals[0][0] < 2.0, arrivals  # the current state at once
    running = [a for a in arrivals if a[2] == "running"]
    # Events of a running job arrive one by one while it runs, not in one block at the end.
    assert len(running) >= 3 and running[-1][0] - running[0][0] >= 0.3, arrivals
