"""The Alembic environment of the rig store: ``env.py`` and one revision a schema change."""
