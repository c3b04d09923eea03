# More rigs than one server can take: two hydrofdi servers behind one broker,
# each subscribed to its own share of the rigs (HYDROFDI_MQTT_TOPICS).
#
#   docker compose -f docs/compose-two-servers.yml --env-file .env up --build   (from the repo root)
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
      HYDROFDI_MQTT_URL: mqtt://mosquitto:1883
      HYDROFDI_MQTT_TOPICS: halls/a/rigs/+/samples
      HYDROFDI_FOXGLOVE_HOST: "0.0.0.0"
    volumes:
      - hall-a-data:/data
    depends_on: [mosquitto]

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
    depends_on: [mosquitto, hall-a]

volumes:
  hall-a-data:
  hall-b-data:
