# cp .env.example .env, put a token in it, then:
#   docker compose up --build   and open http://localhost:8000/?token=<the token>
# The container listens on 0.0.0.0, so the server refuses to start without
# HYDROFDI_API_TOKEN (every write and the ingest socket need it; reads do not).
# Reached by a name other than localhost or an IP address (http://rig-lab:8000),
# list that name in HYDROFDI_ALLOWED_HOSTS in .env: other names get 400.
services:
  hydrofdi:
    build: .
    image: hydrofdi
    ports:
      - "8000:8000"
      - "8765:8765"  # Foxglove live: Open connection -> Foxglove WebSocket -> ws://localhost:8765
    volumes:
      - hydrofdi-data:/data
    env_file:  # every setting set in .env (.env.example lists them all), then these over it
      - path: .env
        required: false
    environment:  # the container's folder and address, the token it needs, its broker by default
      HYDROFDI_DATA_DIR: /data
      HYDROFDI_API_TOKEN: "${HYDROFDI_API_TOKEN:?set HYDROFDI_API_TOKEN in .env (see .env.example)}"
      HYDROFDI_MQTT_URL: "${HYDROFDI_MQTT_URL:-mqtt://mosquitto:1883}"
      HYDROFDI_FOXGLOVE_HOST: "0.0.0.0"
    depends_on:
      - mosquitto
    restart: unless-stopped

  # The rigs' broker: they publish to hydrofdi/rigs/<id>/samples, hydrofdi publishes
  # hydrofdi/rigs/<id>/state (retained) and .../events. Sessions and queued messages are
  # kept on a volume across restarts (deploy/mosquitto.conf: persistence on). Anonymous,
  # and so reachable from this machine only; give it users before opening the port wider.
  mosquitto:
    image: eclipse-mosquitto:2
    command: mosquitto -c /mosquitto/config/mosquitto.conf
    ports:
      - "127.0.0.1:1883:1883"
    volumes:
      - ./deploy/mosquitto.conf:/mosquitto/config/mosquitto.conf:ro
      - mosquitto-data:/mosquitto/data
    restart: unless-stopped

volumes:
  hydrofdi-data:
  mosquitto-data:
