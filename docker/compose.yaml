# geolift against a PostGIS database service. Both run the geolift image (docker/Dockerfile, on a
# pinned Debian base); they share only the database's socket directory. There is no password
# anywhere: the database listens on no network port, and lets in the geolift user by peer
# authentication over that socket (docker/db-server.sh).
#   docker compose -f docker/compose.yaml run --rm geolift info
#   docker compose -f docker/compose.yaml run --rm geolift ingest gis /opt/geolift/examples/delft/bgt/bgt_pand.sqlite
services:
  db:
    image: geolift:local
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["geolift-db-server"]
    volumes:
      - db-data:/var/lib/geolift-db
      - db-socket:/run/geolift-db
    healthcheck:
      test: ["CMD", "pg_isready", "-h", "/run/geolift-db", "-U", "geolift", "-d", "geolift"]
      interval: 2s
      timeout: 5s
      retries: 30

  geolift:
    image: geolift:local
    depends_on:
      db:
        condition: service_healthy
    environment:
      GEOLIFT_DB: postgresql:///geolift?host=/run/geolift-db&user=geolift
    volumes:
      - db-socket:/run/geolift-db
      - geolift-home:/home/geolift/.geolift
      - ../examples:/data:ro
    command: ["info"]

volumes:
  db-data:
  db-socket:
  geolift-home:
