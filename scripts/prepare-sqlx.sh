#!/usr/bin/env bash
# Regenerates the committed query metadata (.sqlx/) after SQL or migrations change: builds a
# scratch database from migrations/ with the sqlite3 shell, then compiles against it with
# SQLX_OFFLINE_DIR set, which makes the sqlx macros write one JSON file per query. Same effect
# as `cargo sqlx prepare --workspace`, without installing sqlx-cli.
set -euo pipefail
cd "$(dirname "$0")/.."
db=$(mktemp -d)/prep.db
for f in migrations/*.sql; do sqlite3 "$db" < "$f"; done
# The table sqlx keeps its migration history in (queried by /readyz).
sqlite3 "$db" "CREATE TABLE _sqlx_migrations (version BIGINT PRIMARY KEY, description TEXT NOT NULL,
  installed_on TIMESTAMP NOT NULL DEFAULT CURRENT_TIMESTAMP, success BOOLEAN NOT NULL,
  checksum BLOB NOT NULL, execution_time BIGINT NOT NULL);"
rm -rf .sqlx && mkdir .sqlx
touch server/src/store/mod.rs
DATABASE_URL="sqlite:$db" SQLX_OFFLINE_DIR="$PWD/.sqlx" cargo build --workspace --all-targets
echo "wrote $(ls .sqlx | wc -l) query files to .sqlx/"
