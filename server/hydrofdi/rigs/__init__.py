"""A rig's memory: the rigs the server knows, their baselines, history and health.

:mod:`hydrofdi.rigs.store` keeps them in a database (SQLite in ``HYDROFDI_DATA_DIR``
by default, PostgreSQL with ``HYDROFDI_DATABASE_URL``); :mod:`hydrofdi.rigs.schema`
declares its tables and ``migrations/`` carries them forward from one version to the next.
"""
