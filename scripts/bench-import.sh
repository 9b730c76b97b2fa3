#!/usr/bin/env bash
# Times a 12 000-row × 64-marker × 3-camera xypts import (2.3 M clicks, 36 MB) against a fresh
# server on a temporary data directory: scripts/bench-import.sh target/release/nodus
# (the file is generated once into the working directory as big.csv; needs curl and python3).
set -euo pipefail
bin=$1; work=$(mktemp -d); port=18931
RUST_LOG=warn "$bin" serve --port $port --data-dir "$work/data" --no-demo >"$work/out" 2>"$work/err" &
pid=$!; trap 'kill $pid; rm -rf $work' EXIT
for _ in $(seq 1 100); do grep -q serving "$work/out" 2>/dev/null && break; sleep 0.2; done
tok=$(grep token "$work/out" | awk '{print $NF}')
api() { curl -sf -H "Authorization: Bearer $tok" -H 'Content-Type: application/json' "$@"; }
sid=$(api -X POST http://127.0.0.1:$port/api/v1/studies -d '{"name":"s"}' | python3 -c 'import json,sys;print(json.load(sys.stdin)["id"])')
tid=$(api -X POST http://127.0.0.1:$port/api/v1/trials -d "{\"study_id\":$sid,\"name\":\"t\",\"frame_rate_hz\":1000,\"frame_count\":12000}" | python3 -c 'import json,sys;print(json.load(sys.stdin)["id"])')
cams=""
for c in 1 2 3; do
  cid=$(api -X POST http://127.0.0.1:$port/api/v1/trials/$tid/cameras -d "{\"name\":\"c$c\",\"width_px\":1024,\"height_px\":1024}" | python3 -c 'import json,sys;print(json.load(sys.stdin)["id"])')
  cams="$cams${cams:+,}$cid"
done
[ -f big.csv ] || python3 -c "
import random
random.seed(1)
m,c=64,3
print(','.join(f'pt{p+1}_cam{k+1}_{a}' for p in range(m) for k in range(c) for a in 'XY'))
for r in range(12000):
    print(','.join(f'{random.uniform(10,1000):.3f}' for _ in range(m*c*2)))
" > big.csv
ls -la big.csv
start=$(date +%s.%N)
curl -s -o /dev/null -w '%{http_code}\n' -H "Authorization: Bearer $tok" -H 'Content-Type: text/csv' --data-binary @big.csv "http://127.0.0.1:$port/api/v1/trials/$tid/digitizations/import?cameras=$cams"
end=$(date +%s.%N)
echo "import: $(python3 -c "print(round($end-$start,1))") s"
