#!/bin/sh
# compose.yaml's database service: PostgreSQL 15 + PostGIS from this image, in the foreground.
# No password and no network: it listens only on a Unix socket in /run/geolift-db (a volume shared
# with the geolift service alone) and lets in the OS user `geolift` as the role `geolift` (peer
# authentication; both containers run this image's uid 10001). The cluster is made in a temporary
# directory and moved into place when complete, so a killed first start is redone, not half-used.
set -eu
bin=/usr/lib/postgresql/15/bin
data=/var/lib/geolift-db/data
socket_dir=/run/geolift-db
server_options="-c listen_addresses= -c unix_socket_directories=$socket_dir"

if [ ! -s "$data/PG_VERSION" ]; then
  work="$data.init"
  rm -rf "$work"
  "$bin/initdb" -D "$work" -U geolift -E UTF8 --locale=C.UTF-8 \
    --auth-local=peer --auth-host=reject >/dev/null
  "$bin/pg_ctl" -D "$work" -o "$server_options" -w -s start
  "$bin/createdb" -h "$socket_dir" -U geolift geolift
  "$bin/pg_ctl" -D "$work" -w -s stop
  mv "$work" "$data"
fi
# shellcheck disable=SC2086  # the options are words
exec "$bin/postgres" -D "$data" $server_options
