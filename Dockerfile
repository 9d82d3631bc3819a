# Multi-stage build: compile with the Rust toolchain, run on a slim Debian.
# The build stage copies exactly what `cargo build` needs: the manifest and lock
# file, the sources (the service's in src/, its engines crate in crates/), the
# migrations and assets compiled into the binary, and the benches and examples
# the manifest declares or the image ships.
# .ci/docker-context builds this same tree without Docker.
FROM rust:1-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY crates crates
COPY migrations migrations
COPY assets assets
COPY benches benches
COPY examples examples
RUN cargo build --release --locked && strip target/release/musclefeas

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home /data musclefeas \
    && mkdir -p /data && chown musclefeas /data
COPY --from=build /src/target/release/musclefeas /usr/local/bin/musclefeas
COPY --from=build /src/examples /usr/share/musclefeas/examples
USER musclefeas
WORKDIR /data
VOLUME ["/data"]
ENV MUSCLEFEAS_LISTEN=0.0.0.0:8080 \
    MUSCLEFEAS_DATABASE=/data/musclefeas.db
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["musclefeas"]
CMD ["serve"]
