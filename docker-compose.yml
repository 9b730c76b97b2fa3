# One Nodus with its SQLite database and blobs in a named volume.
# `docker compose up --build`, then read the first-start admin token with
# `docker compose logs nodus`.
services:
  nodus:
    build: .
    image: nodus:latest
    restart: unless-stopped
    ports:
      - "8080:8080"
    environment:
      NODUS_HOST: 0.0.0.0
      NODUS_PORT: "8080"
      NODUS_DATA_DIR: /data
      RUST_LOG: nodus=info,tower_http=info
    volumes:
      - nodus-data:/data

volumes:
  nodus-data:
