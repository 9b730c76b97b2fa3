"""Drives the demo trial through the Python client that `openapi-python-client` generates from
openapi/openapi.json, as a scripted user would: list the trials, find a demo digitization,
reconstruct it, follow its job to the end, read its metrics and download a figure.

Uses only the generated package (`nodus_client`, found through PYTHONPATH) and the standard
library. Run by tests/it/pyclient.rs as

    python3 drive_demo.py <base URL> <admin token>

and prints one JSON object on its last line of stdout for the test to check. Exits non-zero
(with the reason on stderr) when a step answers other than the spec says it should.
"""

import csv
import io
import json
import sys
import time

from nodus_client import AuthenticatedClient
from nodus_client.api.digitizations import digitizations_list
from nodus_client.api.jobs import (
    figure_get,
    jobs_get,
    reconstructions_create,
    reconstructions_get,
    reconstructions_metrics,
)
from nodus_client.api.trials import trials_list
from nodus_client.models import (
    JobDto,
    PaginatedDigitizationDto,
    PaginatedTrialDto,
    ReconstructionDto,
    ReconstructRequest,
)

# The demo trial is seeded in the background on first start: wait for it this long.
DEMO_DEADLINE_S = 120
# A 24-frame demo reconstruction takes seconds; allow for a loaded machine.
JOB_DEADLINE_S = 120


def fail(message: str) -> None:
    print(f"drive_demo: {message}", file=sys.stderr)
    sys.exit(1)


def expect(value, kind, what: str):
    """`value` if it is a `kind` (the parsed 2xx body), else stop with what the server said."""
    if not isinstance(value, kind):
        fail(f"{what}: expected {kind.__name__}, got {value!r}")
    return value


def main() -> None:
    base_url, token = sys.argv[1], sys.argv[2]
    # Not raise_on_unexpected_status: the client treats a 2xx it has no parser for (the image
    # answers of the figure routes) as unexpected; `expect` and the status checks stand for it.
    client = AuthenticatedClient(base_url=base_url, token=token)
    out = {"seconds": {}}
    started = time.monotonic()
    with client:
        # 1. The trials, and the demo's digitizations once it is seeded (8 operators).
        deadline = time.monotonic() + DEMO_DEADLINE_S
        while True:
            trials = expect(trials_list.sync(client=client), PaginatedTrialDto, "GET /trials")
            digitizations = []
            if trials.count >= 1:
                trial = trials.results[0]
                page = expect(
                    digitizations_list.sync(trial.id, client=client),
                    PaginatedDigitizationDto,
                    "GET /trials/{id}/digitizations",
                )
                digitizations = [d for d in page.results if d.state == "completed"]
            if digitizations:
                break
            if time.monotonic() > deadline:
                fail(f"no demo digitization after {DEMO_DEADLINE_S} s")
            time.sleep(0.5)
        out["seconds"]["demo"] = round(time.monotonic() - started, 1)
        out["trials"] = trials.count
        out["trial_id"] = trial.id
        out["trial_frames"] = trial.frame_count
        digitization = digitizations[0]
        out["digitization_id"] = digitization.id
        out["digitization_points"] = digitization.points

        # 2. Reconstruct it with the defaults; the answer is the job (202).
        res = reconstructions_create.sync_detailed(digitization.id, client=client, body=ReconstructRequest())
        out["submit_status"] = int(res.status_code)
        job = expect(res.parsed, JobDto, "POST /digitizations/{id}/reconstructions")

        # 3. Follow the job to its end.
        deadline = time.monotonic() + JOB_DEADLINE_S
        while job.state in ("queued", "running"):
            if time.monotonic() > deadline:
                fail(f"job {job.id} still {job.state} after {JOB_DEADLINE_S} s")
            time.sleep(0.25)
            job = expect(jobs_get.sync(job.id, client=client), JobDto, "GET /jobs/{id}")
        out["seconds"]["job"] = round(time.monotonic() - started - out["seconds"]["demo"], 1)
        out["job_id"] = job.id
        out["job_kind"] = job.kind
        out["job_state"] = job.state
        out["job_error"] = job.error if isinstance(job.error, str) else None
        if job.state != "succeeded":
            print(json.dumps(out))
            fail(f"job {job.id} {job.state}: {job.error}")
        result = job.result.to_dict() if job.result else {}
        reconstruction_id = result.get("reconstruction_id")
        if not isinstance(reconstruction_id, int):
            fail(f"job {job.id} succeeded without a reconstruction_id: {result!r}")
        reconstruction = expect(
            reconstructions_get.sync(reconstruction_id, client=client),
            ReconstructionDto,
            "GET /reconstructions/{id}",
        )
        out["reconstruction_id"] = reconstruction.id
        out["reconstruction_digitization_id"] = reconstruction.digitization_id

        # 4. Its metrics table (text/csv, which the generated client returns as text).
        metrics = reconstructions_metrics.sync(reconstruction.id, client=client)
        if not isinstance(metrics, str):
            fail(f"GET /reconstructions/{{id}}/metrics.csv: expected text, got {metrics!r}")
        rows = list(csv.DictReader(io.StringIO(metrics)))
        out["metrics_columns"] = list(rows[0].keys()) if rows else []
        out["metrics_rows"] = len(rows)
        wings = sorted({row["wing"] for row in rows if row.get("wing")})
        out["wings"] = wings
        if not wings:
            fail("the metrics name no wing")

        # 5. A figure of the first wing as PNG. The generated client leaves image answers
        #    unparsed (it supports no image/* media type): the bytes are `Response.content`.
        res = figure_get.sync_detailed(reconstruction.id, "fig7.png", client=client, wing=wings[0])
        out["figure"] = {
            "file": "fig7.png",
            "status": int(res.status_code),
            "content_type": res.headers.get("content-type"),
            "bytes": len(res.content),
            "head_hex": res.content[:8].hex(),
        }
    out["seconds"]["total"] = round(time.monotonic() - started, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
