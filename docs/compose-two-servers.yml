# Two hydrofdi servers, one fleet: both keep their rigs in one PostgreSQL, so each lists
# the other's rigs with their history, health and forecasts (GET /api/rigs, the Rigs view).
# Each takes its own rigs' samples from its own MQTT topics (hall A, hall B); rig ids are
# unique across the lab (the topic level after rigs/). From the repo's root:
#   cp .env.example .env, put HYDROFDI_API_TOKEN and POSTGRES_PASSWORD in it, then
#   docker compose -f docs/compose-two-servers.yml up --build
# and open http://localhost:8000/?token=... (hall A) or http://localhost:8001/?token=... (hall B).
# The schema is created, and migrated forward, by whichever server starts first (the other
# waits for it); nothing to set up in PostgreSQL beyond the database below.
x-hydrofdi: &hydrofdi
  build: ..
  image: hydrofdi
  env_file:
    - path: ../.env
      required: false
  depends_on:
    postgres:
      condition: service_healthy
    mosquitto:
      condition: service_started
  restart: unless-stopped

services:
  hall-a:
    <<: *hydrofdi
    ports:
      - "8000:8000"
      - "8765:8765"
    volumes:
      - hall-a-data:/data
    environment:
      HYDROFDI_DATA_DIR: /data
      HYDROFDI_API_TOKEN: "${HYDROFDI_API_TOKEN:?set HYDROFDI_API_TOKEN in .env (see .env.example)}"
      HYDROFDI_DATABASE_URL: "postgresql://hydrofdi:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/hydrofdi"
      HYDROFDI_MQTT_URL: mqtt://mosquitto:1883
      HYDROFDI_MQTT_TOPICS: hydrofdi/hall-a/rigs/+/samples
      HYDROFDI_STREAMS: ""
      HYDROFDI_FOXGLOVE_HOST: "0.0.0.0"

  hall-b:
    <<: *hydrofdi
    ports:
      - "8001:8000"
      - "8766:8765"
    volumes:
      - hall-b-data:/data
    environment:
      HYDROFDI_DATA_DIR: /data
      HYDROFDI_API_TOKEN: "${HYDROFDI_API_TOKEN:?set HYDROFDI_API_TOKEN in .env (see .env.example)}"
      HYDROFDI_DATABASE_URL: "postgresql://hydrofdi:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/hydrofdi"
      HYDROFDI_MQTT_URL: mqtt://mosquitto:1883
      HYDROFDI_MQTT_TOPICS: hydrofdi/hall-b/rigs/+/samples
      HYDROFDI_STREAMS: ""
      HYDROFDI_FOXGLOVE_HOST: "0.0.0.0"

  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: hydrofdi
      POSTGRES_DB: hydrofdi
      POSTGRES_PASSWORD: "${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}"
    volumes:
      - fleet-db:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "hydrofdi", "-d", "hydrofdi"]
      interval: 2s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  # Anonymous, reachable from this machine only: give it users before opening the port wider.
  mosquitto:
    image: eclipse-mosquitto:2
    command: mosquitto -c /mosquitto-no-auth.conf
    ports:
      - "127.0.0.1:1883:1883"
    restart: unless-stopped

volumes:
  hall-a-data:
  hall-b-data:
  fleet-db:
