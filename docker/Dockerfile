# geolift on Debian bookworm: a build stage with the -dev packages, a runtime stage with only the
# shared libraries, PostgreSQL + PostGIS (for the embedded database) and the examples.
#   docker build -f docker/Dockerfile -t geolift .
#   docker run --rm geolift info                 # embedded database inside the container
#   docker compose -f docker/compose.yaml up     # geolift against a PostGIS service

FROM debian:bookworm AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . /src
WORKDIR /src
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGEOLIFT_BUILD_TESTS=OFF \
 && cmake --build /build --target geolift

FROM debian:bookworm-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
RUN mkdir -p /etc/postgresql-common \
 && echo "create_main_cluster = false" > /etc/postgresql-common/createcluster.conf \
 && apt-get update \
 && apt-get install -y --no-install-recommends \
      ca-certificates acl libgdal32 libpq5 libyaml-cpp0.7 libspdlog1.10 libfmt9 libxxhash0 \
      libembree3-3 libtbb12 libzip4 libgeographiclib23 libgmp10 \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 \
      postgresql-15 postgresql-15-postgis-3 postgresql-client-15 \
 && rm -rf /var/lib/apt/lists/*
# geolift runs geolift-full (every command but lift, export and db) from beside itself.
COPY --from=build /build/bin/geolift /build/bin/geolift-full /usr/local/bin/
COPY examples /opt/geolift/examples
RUN useradd --create-home --shell /bin/bash geolift
USER geolift
WORKDIR /home/geolift
ENV GEOLIFT_HOME=/home/geolift/.geolift
ENTRYPOINT ["geolift"]
CMD ["--help"]
