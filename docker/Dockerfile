# A thin wrapper over the scripts that CI runs every day.
FROM debian:bookworm
WORKDIR /opt/vgl
COPY . .
RUN ./scripts/install-deps && ./scripts/build
EXPOSE 8080
VOLUME ["/opt/vgl/var"]
CMD ["./build/bin/vgl", "serve", "--host", "0.0.0.0", "--port", "8080", "--db", "var/vgl.sqlite"]
