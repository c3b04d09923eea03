"""Alembic's environment for the rig store, run by :meth:`hydrofdi.rigs.store.RigStore.open`.

The store hands over its open connection (``config.attributes["connection"]``), so
migrations run in the store's transaction; there is no ``alembic.ini`` to find.
A schema change is one new file in ``versions/``: ``revision`` a new id,
``down_revision`` the last one, ``upgrade()`` in ``op`` calls.
"""

from alembic import context

from hydrofdi.rigs.schema import metadata



def run_migrations() -> None:
    """Run the revisions Alembic chose, on the store's connection."""
    connection = context.config.attributes["connection"]
    context.configure(connection=connection, target_metadata=metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


if hasattr(context, "config"):  # run by Alembic; imported anywhere else, it does nothing
    run_migrations()
