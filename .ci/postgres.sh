#!/usr/bin/env bash
# Start a PostgreSQL server on loopback for the distributed-tuning test (tests/test_tune.py),
# installing Debian's package if the machine has none. Prints the URL to use, or nothing.
set -uo pipefail
as_postgres() { su postgres -s /bin/sh -c "$1"; }
if [ ! -d /usr/lib/postgresql ]; then
  export DEBIAN_FRONTEND=noninteractive
  (apt-get update -qq && apt-get install -y -qq postgresql) >/dev/null 2>&1 || exit 0
fi
version=$(ls /usr/lib/postgresql | sort -n | tail -n 1)
pg_lsclusters 2>/dev/null | grep -q "^$version \+main" || pg_createcluster "$version" main >/dev/null 2>&1
pg_ctlcluster "$version" main start >/dev/null 2>&1 || true
for _ in $(seq 1 30); do
  as_postgres "pg_isready -q -h 127.0.0.1" && break
  sleep 1
done
as_postgres "psql -qtAc \"SELECT 1 FROM pg_roles WHERE rolname='hevrl'\"" | grep -q 1 \
  || as_postgres "psql -qc \"CREATE ROLE hevrl LOGIN PASSWORD 'hevrl'\"" >/dev/null
as_postgres "psql -qtAc \"SELECT 1 FROM pg_database WHERE datname='hevrl'\"" | grep -q 1 \
  || as_postgres "createdb -O hevrl hevrl" >/dev/null
echo "postgresql://hevrl:hevrl@127.0.0.1:5432/hevrl"
