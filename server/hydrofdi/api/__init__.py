"""The server: REST and WebSocket API over the live streams and the analyses (docs/protocol.md)."""
