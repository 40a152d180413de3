# Two stages: build the Debian package with the project's own scripts, then install only that
# package (and the runtime libraries it declares) in a slim image.
#   docker build -f docker/Dockerfile -t vgl .
#   docker run -p 8080:8080 -v vgl-data:/var/lib/vgl -v $PWD/token:/run/secrets/vgl_token:ro vgl
# Listening beyond loopback needs a bearer token: the file mounted at /run/secrets/vgl_token.
FROM debian:bookworm AS build
WORKDIR /src
COPY . .
RUN ./scripts/install-deps \
 && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF -DVGL_BENCH=OFF \
 && cmake --build build \
 && cd build && cpack -G DEB

FROM debian:bookworm-slim
COPY --from=build /src/build/vgl_*.deb /tmp/
RUN apt-get update \
 && apt-get install -y --no-install-recommends /tmp/vgl_*.deb \
 && rm -rf /var/lib/apt/lists/* /tmp/vgl_*.deb \
 && useradd --system --home-dir /var/lib/vgl --create-home vgl
USER vgl
WORKDIR /var/lib/vgl
EXPOSE 8080
VOLUME ["/var/lib/vgl"]
CMD ["vgl", "serve", "--host", "0.0.0.0", "--port", "8080", "--db", "/var/lib/vgl/vgl.sqlite", \
     "--token-file", "/run/secrets/vgl_token"]
