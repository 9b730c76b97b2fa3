#!/usr/bin/env bash
# Times default exports of the demo trial's reconstructions against a fresh server on a
# temporary data directory: scripts/bench-export.sh target/release/nodus (needs python3).
# For each of four demo digitizations: reconstruct, then either export at once (the accuracy
# cache cold: the export scores the masks) or GET …/accuracy first (cached), then export;
# prints wall time (submit → done, polling the job) and the server's CPU seconds.
set -euo pipefail
bin=$1; work=$(mktemp -d); port=18932
RUST_LOG=warn "$bin" serve --port $port --data-dir "$work/data" >"$work/out" 2>"$work/err" &
pid=$!; trap 'kill $pid; rm -rf $work' EXIT
for _ in $(seq 1 100); do grep -q serving "$work/out" 2>/dev/null && break; sleep 0.2; done
tok=$(grep token "$work/out" | awk '{print $NF}')
python3 - "http://127.0.0.1:$port" "$tok" "$pid" <<'PY'
import json, os, sys, time, urllib.request
base, tok, pid = sys.argv[1:4]
def cpu():
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Authorization", "Bearer " + tok)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=600) as r:
        return json.loads(r.read())
def wait(job):
    while True:
        j = call("GET", f"/api/v1/jobs/{job}")
        if j["state"] in ("succeeded", "failed", "cancelled"):
            assert j["state"] == "succeeded", j
            return j
        time.sleep(0.02)
digs = []
while len(digs) < 4:
    time.sleep(1)
    digs = [d["id"] for t in call("GET", "/api/v1/trials")["results"]
            for d in call("GET", f"/api/v1/trials/{t['id']}/digitizations")["results"]]
for d, warm in zip(digs, [False, True, False, True]):
    rid = call("GET", wait(call("POST", f"/api/v1/digitizations/{d}/reconstructions", {})["id"])["result_url"])["id"]
    if warm:
        c0, t0 = cpu(), time.time()
        call("GET", f"/api/v1/reconstructions/{rid}/accuracy")
        print(f"GET accuracy (scores, fills the cache): {time.time() - t0:.2f} s, {cpu() - c0:.2f} s CPU")
    c0, t0 = cpu(), time.time()
    done = wait(call("POST", f"/api/v1/reconstructions/{rid}/exports")["id"])
    wall, used = time.time() - t0, cpu() - c0
    meta = call("GET", done["result_url"])
    print(f"export, accuracy {'cached' if warm else 'cold'}: {wall:.2f} s, {used:.2f} s CPU, "
          f"{meta['size_bytes'] / 1e6:.1f} MB; load {os.getloadavg()[0]:.1f}")
PY
