#!/usr/bin/env bash
# Make sure the servers of the test suite answer before pytest runs:
#   PostgreSQL on 127.0.0.1:$PG_PORT (default 5432), trust auth on loopback TCP for the users
#   postgres and root (what tests/app/conftest.py connects as);
#   Redis on 127.0.0.1:$REDIS_PORT (default 6379).
# Quiet when both already answer. Otherwise, as root, installs the Debian packages
# (postgresql, redis-server; apt-get update first, only when something is missing) and starts
# them: the PostgreSQL cluster serving $PG_PORT (created with pg_createcluster when there is
# none), Redis daemonized. Says what it did, or why it could not; never fails the run (exit 0):
# without a server the PostgreSQL tests skip with the reason, as before.
# EXOHAND_TEST_PG_URL set: the tests use that server, PostgreSQL is left alone here.
# EXOHAND_SKIP_SERVICES=1: do nothing.
set -uo pipefail

PG_PORT=${PG_PORT:-5432}
REDIS_PORT=${REDIS_PORT:-6379}
HOST=127.0.0.1
RUN_DIR=${EXOHAND_SERVICES_DIR:-/tmp/exohand-services-$(id -u)}
APT_UPDATED=0

say() { echo "services: $*"; }

# TCP connect to $HOST:$1 within 2 s (what the test fixtures check).
answers() { timeout 2 bash -c "exec 3<>/dev/tcp/$HOST/$1" 2>/dev/null; }

# Wait up to $2 seconds for $HOST:$1 to answer.
wait_for() {
  local port=$1 deadline=$((SECONDS + $2))
  while ((SECONDS < deadline)); do
    answers "$port" && return 0
    sleep 0.5
  done
  answers "$port"
}

is_root() { [ "$(id -u)" = 0 ]; }

# apt-get install the packages $@ (as root only; apt-get update once, first).
apt_install() {
  if ! is_root; then
    say "not root: cannot install $*"
    return 1
  fi
  if ! command -v apt-get >/dev/null; then
    say "no apt-get on this machine: cannot install $*"
    return 1
  fi
  if [ "$APT_UPDATED" = 0 ]; then
    say "apt-get update"
    apt-get update -q >/dev/null || { say "apt-get update failed"; return 1; }
    APT_UPDATED=1
  fi
  say "apt-get install -y $*"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@" >/dev/null || {
    say "apt-get install $* failed"
    return 1
  }
}

# Newest installed PostgreSQL server version (Debian layout), empty if none.
pg_version() {
  local d
  d=$(ls -d /usr/lib/postgresql/*/bin/postgres 2>/dev/null | sort -V | tail -n 1)
  [ -n "$d" ] && basename "$(dirname "$(dirname "$d")")"
}

# "version name" of the cluster configured for port $1, empty if none.
pg_cluster_on_port() {
  pg_lsclusters -h 2>/dev/null | awk -v p="$1" '$3 == p { print $1, $2; exit }'
}

# Trust on loopback TCP for postgres and root, and listening on $HOST only, for cluster $1 $2.
pg_configure() {
  local ver=$1 name=$2 hba marker="# exohand test server (scripts/services.sh)"
  hba=$(pg_conftool -s "$ver" "$name" show hba_file 2>/dev/null || echo "/etc/postgresql/$ver/$name/pg_hba.conf")
  if ! grep -qF "$marker" "$hba" 2>/dev/null; then
    # First match wins in pg_hba.conf: these lines go first.
    { printf '%s\n' "$marker" \
        "host all postgres 127.0.0.1/32 trust" \
        "host all root 127.0.0.1/32 trust"
      cat "$hba"; } >"$hba.exohand" && cat "$hba.exohand" >"$hba" && rm -f "$hba.exohand"
  fi
  # listen_addresses in an included file (pg_conftool leaves 127.0.0.1 unquoted, a syntax
  # error); Debian's postgresql.conf includes conf.d last, so it wins.
  local conf="/etc/postgresql/$ver/$name/postgresql.conf" extra
  extra="/etc/postgresql/$ver/$name/conf.d/exohand-test.conf"
  if ! grep -Eq "^[[:space:]]*include_dir[[:space:]]*=[[:space:]]*'conf\.d'" "$conf"; then
    extra=$conf
  fi
  if ! grep -qF "$marker" "$extra" 2>/dev/null; then
    printf '%s\n' "$marker" "listen_addresses = '$HOST'" >>"$extra"
    chown --reference="$conf" "$extra" 2>/dev/null
  fi
}

ensure_postgres() {
  if [ -n "${EXOHAND_TEST_PG_URL:-}" ] || answers "$PG_PORT"; then
    return 0
  fi
  say "PostgreSQL does not answer on $HOST:$PG_PORT"
  if ! is_root; then
    say "not root: cannot install or start PostgreSQL; the PostgreSQL tests will be skipped"
    return 0
  fi
  if [ -z "$(pg_version)" ] || ! command -v pg_createcluster >/dev/null; then
    apt_install postgresql || { say "the PostgreSQL tests will be skipped"; return 0; }
  fi
  local ver name cluster
  ver=$(pg_version)
  cluster=$(pg_cluster_on_port "$PG_PORT")
  if [ -n "$cluster" ]; then
    read -r ver name <<<"$cluster"
  else
    name=main
    if [ "$PG_PORT" != 5432 ] || [ -d "/etc/postgresql/$ver/main" ]; then
      name="exohand_$PG_PORT"
    fi
    say "creating PostgreSQL cluster $ver/$name on port $PG_PORT"
    pg_createcluster "$ver" "$name" -p "$PG_PORT" >/dev/null ||
      { say "pg_createcluster failed; the PostgreSQL tests will be skipped"; return 0; }
  fi
  pg_configure "$ver" "$name"
  say "starting PostgreSQL cluster $ver/$name on $HOST:$PG_PORT (trust for postgres, root on loopback TCP)"
  if pg_lsclusters -h | awk -v v="$ver" -v n="$name" '$1 == v && $2 == n && $4 == "online" {f=1} END {exit !f}'; then
    pg_ctlcluster "$ver" "$name" restart >/dev/null 2>&1
  else
    pg_ctlcluster "$ver" "$name" start >/dev/null 2>&1
  fi
  if ! wait_for "$PG_PORT" 30; then
    say "PostgreSQL $ver/$name did not come up (see /var/log/postgresql/postgresql-$ver-$name.log); the PostgreSQL tests will be skipped"
    return 0
  fi
  # The role root for runs as root (the fixtures try postgres, then root).
  "/usr/lib/postgresql/$ver/bin/psql" -h "$HOST" -p "$PG_PORT" -U postgres -d postgres -qtA \
    -c "DO \$\$ BEGIN IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'root') THEN CREATE ROLE root SUPERUSER LOGIN; END IF; END \$\$" \
    >/dev/null 2>&1 || say "could not create the role root (the tests connect as postgres)"
  say "PostgreSQL answers on $HOST:$PG_PORT"
}

ensure_redis() {
  if answers "$REDIS_PORT"; then
    return 0
  fi
  say "Redis does not answer on $HOST:$REDIS_PORT"
  if ! command -v redis-server >/dev/null; then
    apt_install redis-server || { say "Redis is not available"; return 0; }
    # The package may have started its own server on the default port.
    answers "$REDIS_PORT" && { say "Redis answers on $HOST:$REDIS_PORT"; return 0; }
  fi
  local dir="$RUN_DIR/redis-$REDIS_PORT"
  mkdir -p "$dir" && chmod 700 "$dir" || { say "cannot create $dir; Redis not started"; return 0; }
  say "starting redis-server on $HOST:$REDIS_PORT (daemonized, data and log in $dir)"
  redis-server --bind "$HOST" --port "$REDIS_PORT" --daemonize yes --dir "$dir" \
    --pidfile "$dir/redis.pid" --logfile "$dir/redis.log" --save "" --appendonly no \
    >/dev/null 2>&1
  if wait_for "$REDIS_PORT" 10; then
    say "Redis answers on $HOST:$REDIS_PORT (pid $(cat "$dir/redis.pid" 2>/dev/null || echo ?))"
  else
    say "redis-server did not come up (see $dir/redis.log)"
  fi
}

if [ "${EXOHAND_SKIP_SERVICES:-0}" != 1 ]; then
  ensure_postgres
  ensure_redis
fi
exit 0
