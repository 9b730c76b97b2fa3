"""Checks that a docker-compose file parses and has the shape Nodus needs: a `nodus` service
built from this repository, publishing 8080, with a named volume for the data directory."""
import sys

import yaml

path = sys.argv[1]
doc = yaml.safe_load(open(path))
svc = doc["services"]["nodus"]
assert "build" in svc, "nodus is built from the repository"
assert any(str(p).endswith("8080") for p in svc["ports"]), "publishes 8080"
volumes = doc["volumes"]
mounts = [str(v).split(":") for v in svc["volumes"]]
assert any(m[0] in volumes and m[1] == svc["environment"]["NODUS_DATA_DIR"] for m in mounts), \
    "a named volume holds NODUS_DATA_DIR"
print(f"{path}: services {sorted(doc['services'])}, volumes {sorted(volumes)}")
