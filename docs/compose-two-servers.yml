# More rigs than one server can take: two hydrofdi servers behind one broker,
# each subscribed to its own share of the rigs (HYDROFDI_MQTT_TOPICS), and one
# fleet: both keep their rigs in one PostgreSQL, so each lists the other's rigs
# with their history, health and forecasts (GET /api/rigs, the Rigs view).
#
#   docker compose -f docs/compose-two-servers.yml --env-file .env up --build   (from the repo root)
#
# with HYDROFDI_API_TOKEN and POSTGRES_PASSWORD in .env. Whichever server starts
# first creates the schema (and migrates it forward after an update); the other
# waits for it.
#
# MQTT filters match whole levels, so the share is a topic tree: the rigs of
# hall A publish to halls/a/rigs/<id>/samples, those of hall B to
# halls/b/rigs/<id>/samples (the stream id is the level after rigs/, so ids
# must differ across halls). Both servers publish their streams' states and
# events to hydrofdi/rigs/<id>/state and .../events on the same broker: one
# subscriber (a PLC, SCADA, Node-RED) reads them all, and one Prometheus scrapes
# both /metrics (label stream). A broker cluster works the same way: point
# HYDROFDI_MQTT_URL at it.
services:
  mosquitto:
    image: eclipse-mosquitto:2
    command: mosquitto -c /mosquitto-no-auth.conf
    ports:
      - "127.0.0.1:1883:1883"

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

  hall-a:
    build: ..
    image: hydrofdi
    ports:
      - "8001:8000"
      - "8766:8765"
    environment: &common
      HYDROFDI_API_TOKEN: "${HYDROFDI_API_TOKEN:?set HYDROFDI_API_TOKEN in .env (see .env.example)}"
      HYDROFDI_STREAMS: ""
      HYDROFDI_DATA_DIR: /data
      HYDROFDI_DATABASE_URL: "postgresql://hydrofdi:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/hydrofdi"
      HYDROFDI_MQTT_URL: mqtt://mosquitto:1883
      HYDROFDI_MQTT_TOPICS: halls/a/rigs/+/samples
      HYDROFDI_FOXGLOVE_HOST: "0.0.0.0"
    volumes:
      - hall-a-data:/data
    depends_on:
      mosquitto:
        condition: service_started
      postgres:
        condition: service_healthy

  hall-b:
    image: hydrofdi
    ports:
      - "8002:8000"
      - "8767:8765"
    environment:
      <<: *common
      HYDROFDI_MQTT_TOPICS: halls/b/rigs/+/samples
    volumes:
      - hall-b-data:/data
    depends_on:
      mosquitto:
        condition: service_started
      postgres:
        condition: service_healthy
      hall-a:
        condition: service_started

volumes:
  hall-a-data:
  hall-b-data:
  fleet-db:
