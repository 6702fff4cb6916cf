# geolift against a PostGIS 3 server (the official postgis image on Debian bookworm).
#   docker compose -f docker/compose.yaml run --rm geolift info
#   docker compose -f docker/compose.yaml run --rm geolift ingest gis /opt/geolift/examples/delft/bgt/bgt_pand.sqlite
services:
  postgis:
    image: postgis/postgis:15-3.3
    environment:
      POSTGRES_USER: geolift
      POSTGRES_PASSWORD: geolift
      POSTGRES_DB: geolift
    volumes:
      - postgis-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U geolift -d geolift"]
      interval: 2s
      timeout: 5s
      retries: 30

  geolift:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    depends_on:
      postgis:
        condition: service_healthy
    environment:
      GEOLIFT_DB: postgresql://geolift:geolift@postgis:5432/geolift
    volumes:
      - ../examples:/data:ro
    command: ["info"]

volumes:
  postgis-data:
