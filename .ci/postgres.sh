# shellcheck shell=bash
# A throw-away PostgreSQL server on 127.0.0.1 for the Optuna-storage tests (tests/tune/).
#
# Source it (it exports a variable):    source .ci/postgres.sh
#
# On success it exports SB3_VLOG_TEST_POSTGRES_URL=postgresql://USER:PASS@127.0.0.1:PORT/DB.
# It never fails the caller (safe under `set -e`): if PostgreSQL cannot be installed or started it
# prints why and leaves the variable unset, and the PostgreSQL tests skip saying so.
#
# - Installs Debian's `postgresql` with apt-get when no server binaries are found (root, or sudo -n).
# - Runs its own cluster in $SB3_VLOG_PG_DIR (default /tmp/sb3_vlog_pg), listening on 127.0.0.1
#   only, port $SB3_VLOG_PG_PORT (default 55432); the Unix socket lives in that directory.
# - Idempotent: a second run finds the cluster initialised and the server up, and returns at once.
# - Stop the server with: pg_ctl -D "$SB3_VLOG_PG_DIR/data" stop   (as the user that owns it)
# - Set SB3_VLOG_SKIP_POSTGRES=1 to skip all of it.

_sb3_vlog_pg_up() (
    # a subshell: nothing here can exit or change the caller; prints the URL on success
    set +e
    say() { echo "postgres.sh: $*" >&2; }
    port="${SB3_VLOG_PG_PORT:-55432}"
    base="${SB3_VLOG_PG_DIR:-/tmp/sb3_vlog_pg}"
    data="$base/data"
    user=sb3vlog
    pass=sb3vlog
    db=sb3vlog_test

    find_bin() {
        local dir
        dir=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
        if [ -n "$dir" ] && [ -x "$dir/initdb" ] && [ -x "$dir/pg_ctl" ]; then
            echo "$dir"
        elif command -v initdb >/dev/null 2>&1 && command -v pg_ctl >/dev/null 2>&1; then
            dirname "$(command -v initdb)"
        fi
    }

    bin=$(find_bin)
    if [ -z "$bin" ]; then
        if ! command -v apt-get >/dev/null 2>&1; then
            say "no PostgreSQL server binaries and no apt-get: skipping the PostgreSQL tests."
            exit 1
        fi
        if [ "$(id -u)" -eq 0 ]; then
            apt=(apt-get)
        elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
            apt=(sudo -n apt-get)
        else
            say "no PostgreSQL server binaries and no root to install them: skipping the PostgreSQL tests."
            exit 1
        fi
        say "installing Debian's postgresql with apt-get ..."
        export DEBIAN_FRONTEND=noninteractive
        if ! timeout 600 "${apt[@]}" install -y -q --no-install-recommends postgresql >/dev/null 2>&1; then
            timeout 300 "${apt[@]}" update -q >/dev/null 2>&1
            if ! timeout 600 "${apt[@]}" install -y -q --no-install-recommends postgresql >/dev/null 2>&1; then
                say "apt-get install postgresql failed (no network or no package lists?): skipping the PostgreSQL tests."
                exit 1
            fi
        fi
        bin=$(find_bin)
        if [ -z "$bin" ]; then
            say "postgresql installed but no initdb/pg_ctl found: skipping the PostgreSQL tests."
            exit 1
        fi
    fi

    # the server must not run as root: use Debian's postgres account when we are root
    if [ "$(id -u)" -eq 0 ]; then
        if ! id postgres >/dev/null 2>&1; then
            say "running as root but there is no 'postgres' user to run the server: skipping the PostgreSQL tests."
            exit 1
        fi
        if command -v runuser >/dev/null 2>&1; then
            as_pg() { runuser -u postgres -- "$@"; }
        else
            as_pg() { su -s /bin/sh postgres -c "$(printf '%q ' "$@")"; }
        fi
        mkdir -p "$base" && chown postgres: "$base" && chmod 700 "$base"
    else
        as_pg() { "$@"; }
        mkdir -p "$base" && chmod 700 "$base"
    fi

    if [ ! -s "$data/PG_VERSION" ]; then
        say "initialising a cluster in $data ..."
        pwfile="$base/.pw"
        echo "$pass" >"$pwfile" && chmod 600 "$pwfile"
        [ "$(id -u)" -eq 0 ] && chown postgres: "$pwfile"
        # the superuser is $user (password $pass); TCP connections need the password, the socket (in $base) does not
        if ! as_pg "$bin/initdb" -D "$data" -U "$user" --pwfile="$pwfile" --auth-local=trust --auth-host=scram-sha-256 \
            -E UTF8 --no-sync >"$base/initdb.log" 2>&1; then
            say "initdb failed (see $base/initdb.log): skipping the PostgreSQL tests."
            rm -f "$pwfile"
            exit 1
        fi
        rm -f "$pwfile"
    fi

    if ! as_pg "$bin/pg_ctl" -D "$data" status >/dev/null 2>&1; then
        if ! as_pg "$bin/pg_ctl" -D "$data" -l "$base/server.log" -w -t 60 \
            -o "-c listen_addresses=127.0.0.1 -p $port -k $base -c fsync=off -c max_connections=200" start >/dev/null 2>&1; then
            say "the server did not start (port $port taken? see $base/server.log): skipping the PostgreSQL tests."
            exit 1
        fi
    fi

    psql_sock() { as_pg "$bin/psql" -h "$base" -p "$port" -U "$user" -d postgres -v ON_ERROR_STOP=1 -qtA "$@"; }
    if ! psql_sock -c "select 1" >/dev/null 2>&1; then
        say "the server runs but does not answer on port $port (another cluster in $data?): skipping the PostgreSQL tests."
        exit 1
    fi
    if [ "$(psql_sock -c "select 1 from pg_database where datname = '$db'" 2>/dev/null)" != "1" ]; then
        if ! psql_sock -c "create database $db" >/dev/null 2>&1; then
            say "could not create database $db: skipping the PostgreSQL tests."
            exit 1
        fi
    fi
    echo "postgresql://$user:$pass@127.0.0.1:$port/$db"
)

if [ -n "${SB3_VLOG_SKIP_POSTGRES:-}" ]; then
    echo "postgres.sh: SB3_VLOG_SKIP_POSTGRES is set: skipping the PostgreSQL tests." >&2
elif [ -n "${SB3_VLOG_TEST_POSTGRES_URL:-}" ]; then
    echo "postgres.sh: using the given SB3_VLOG_TEST_POSTGRES_URL." >&2
elif _sb3_vlog_pg_url=$(_sb3_vlog_pg_up); then
    export SB3_VLOG_TEST_POSTGRES_URL="$_sb3_vlog_pg_url"
    echo "postgres.sh: PostgreSQL ready at ${SB3_VLOG_TEST_POSTGRES_URL%%:*}://...@${SB3_VLOG_TEST_POSTGRES_URL#*@}" >&2
fi
unset -f _sb3_vlog_pg_up
unset _sb3_vlog_pg_url
true
