"""A rig's memory: its stored baseline, its history and its health trend.

``baseline.py`` (what commissioning stores and a stream starts from),
``health.py`` (the health points of a monitor), ``trend.py`` (trend and
forecast of a parameter's history), ``commissioning.py`` (commissioning a rig
and analysing a recording against it).
"""
