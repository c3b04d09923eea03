# cp .env.example .env, put a token in it, then:
#   docker compose up --build   and open http://localhost:8000/?token=<the token>
# The container listens on 0.0.0.0, so the server refuses to start without
# HYDROFDI_API_TOKEN (every write and the ingest socket need it; reads do not).
services:
  hydrofdi:
    build: .
    image: hydrofdi
    ports:
      - "8000:8000"
    volumes:
      - hydrofdi-data:/data
    environment:
      HYDROFDI_DATA_DIR: /data
      HYDROFDI_STREAMS: "sim:demo"
      HYDROFDI_RECORD: "0"
      HYDROFDI_MAX_UPLOAD_MB: "512"
      HYDROFDI_API_TOKEN: "${HYDROFDI_API_TOKEN:?set HYDROFDI_API_TOKEN in .env (see .env.example)}"
      HYDROFDI_INGEST_TOKEN: "${HYDROFDI_INGEST_TOKEN:-}"
      HYDROFDI_ALLOWED_ORIGINS: "${HYDROFDI_ALLOWED_ORIGINS:-}"
    restart: unless-stopped

volumes:
  hydrofdi-data:
