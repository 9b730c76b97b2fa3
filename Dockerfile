# Builds the `nodus` binary from the committed sources and query metadata (.sqlx/), then runs
# it in a slim image. The data directory is a volume (see docker-compose.yml).
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
ENV SQLX_OFFLINE=true
RUN cargo build --release --locked -p nodus

FROM debian:bookworm-slim
RUN useradd --system --home /data nodus && mkdir -p /data && chown nodus /data
COPY --from=build /src/target/release/nodus /usr/local/bin/nodus
USER nodus
ENV NODUS_HOST=0.0.0.0 NODUS_PORT=8080 NODUS_DATA_DIR=/data
EXPOSE 8080
VOLUME /data
ENTRYPOINT ["nodus"]
CMD ["serve"]
