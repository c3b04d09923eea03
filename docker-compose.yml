# docker compose up --build   then open http://localhost:8000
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
      # HYDROFDI_INGEST_TOKEN: change-me
    restart: unless-stopped

volumes:
  hydrofdi-data:
