# geolift on Debian bookworm: a build stage with the -dev packages, a runtime stage with only the
# shared libraries, PostgreSQL + PostGIS (for the embedded database and for compose's database
# service) and the examples.
#   docker build -f docker/Dockerfile -t geolift .
#   docker run --rm -v geolift-home:/home/geolift/.geolift geolift info   # embedded database
#   docker compose -f docker/compose.yaml run --rm geolift info          # against compose's db
# The base images are pinned to an exact Debian point release (12.8); move both tags together, on
# purpose (for a byte-exact pin, add the digest: debian:12.8-slim@sha256:...).

FROM debian:12.8 AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . /src
WORKDIR /src
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGEOLIFT_BUILD_TESTS=OFF \
 && cmake --build /build --target geolift

FROM debian:12.8-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
RUN mkdir -p /etc/postgresql-common \
 && echo "create_main_cluster = false" > /etc/postgresql-common/createcluster.conf \
 && apt-get update \
 && apt-get install -y --no-install-recommends \
      ca-certificates acl libgdal32 libpq5 libyaml-cpp0.7 libspdlog1.10 libfmt9 libxxhash0 \
      libembree3-3 libtbb12 libzip4 libgeographiclib23 libgmp10 \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-features2d406 libsqlite3-0 \
      postgresql-15 postgresql-15-postgis-3 postgresql-client-15 \
 && rm -rf /var/lib/apt/lists/*
# geolift runs geolift-full (every command but lift, export and db) from beside itself.
COPY --from=build /build/bin/geolift /build/bin/geolift-full /usr/local/bin/
COPY docker/db-server.sh /usr/local/bin/geolift-db-server
COPY examples /opt/geolift/examples
# One fixed uid: compose's database service runs this image too, and peer authentication over
# their shared socket maps the client's uid to the same user name on both sides.
RUN useradd --create-home --uid 10001 --shell /bin/bash geolift \
 && mkdir -p /home/geolift/.geolift /var/lib/geolift-db /run/geolift-db \
 && chown geolift:geolift /home/geolift/.geolift /var/lib/geolift-db /run/geolift-db \
 && chmod 700 /home/geolift/.geolift /var/lib/geolift-db
USER geolift
WORKDIR /home/geolift
ENV GEOLIFT_HOME=/home/geolift/.geolift
# The project (the embedded cluster, its configuration) outlives the container.
VOLUME ["/home/geolift/.geolift"]
ENTRYPOINT ["geolift"]
CMD ["--help"]
