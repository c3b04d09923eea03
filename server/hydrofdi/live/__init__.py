"""Live streams: sources paced by the wall clock, per-stream monitors, history and recording.

asyncio only, no web framework: ``hydrofdi.api`` puts them behind WebSockets.
"""
