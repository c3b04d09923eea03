"""The first schema: rigs, commissionings, episodes, events, analyses, health points, limits.

Revision ID: 0001
Revises: (none)
"""

import sqlalchemy as sa
from alembic import op

from hydrofdi.rigs.schema import UTCDateTime

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

_document = sa.JSON().with_variant(sa.dialects.postgresql.JSONB(), "postgresql")


def _rig() -> sa.Column:
    return sa.Column("rig_id", sa.String(200), sa.ForeignKey("rigs.id", ondelete="CASCADE"), nullable=False)


def upgrade() -> None:
    op.create_table("rigs", sa.Column("id", sa.String(200), primary_key=True),
                    sa.Column("preset", sa.String(100), nullable=False),
                    sa.Column("created_at", UTCDateTime(), nullable=False),
                    sa.Column("last_seen", UTCDateTime(), nullable=False),
                    sa.Column("state", sa.String(50), nullable=True))
    op.create_table("commissionings", sa.Column("id", sa.Integer, primary_key=True, autoincrement=True), _rig(),
                    sa.Column("preset", sa.String(100), nullable=False),
                    sa.Column("recorded_at", UTCDateTime(), nullable=False),
                    sa.Column("source", sa.String(1000), nullable=False),
                    sa.Column("baseline", _document, nullable=False))
    op.create_index("ix_commissionings_rig", "commissionings", ["rig_id", "recorded_at"])
    op.create_table("episodes", sa.Column("id", sa.Integer, primary_key=True, autoincrement=True), _rig(),
                    sa.Column("start", UTCDateTime(), nullable=False),
                    sa.Column("end", UTCDateTime(), nullable=True),
                    sa.Column("channel", sa.String(100), nullable=True),
                    sa.Column("diagnosis", _document, nullable=True))
    op.create_index("ix_episodes_rig_start", "episodes", ["rig_id", "start"])
    op.create_table("events", sa.Column("id", sa.Integer, primary_key=True, autoincrement=True), _rig(),
                    sa.Column("at", UTCDateTime(), nullable=False),
                    sa.Column("kind", sa.String(100), nullable=False),
                    sa.Column("body", _document, nullable=False))
    op.create_index("ix_events_rig_at", "events", ["rig_id", "at"])
    op.create_table("analyses", sa.Column("id", sa.Integer, primary_key=True, autoincrement=True), _rig(),
                    sa.Column("recorded_at", UTCDateTime(), nullable=False),
                    sa.Column("source", sa.String(1000), nullable=False),
                    sa.Column("summary", _document, nullable=False))
    op.create_index("ix_analyses_rig_recorded", "analyses", ["rig_id", "recorded_at"])
    op.create_table("health_points", sa.Column("id", sa.Integer, primary_key=True, autoincrement=True), _rig(),
                    sa.Column("parameter", sa.String(100), nullable=False),
                    sa.Column("unit", sa.String(50), nullable=False),
                    sa.Column("t", UTCDateTime(), nullable=False),
                    sa.Column("estimate", sa.Float, nullable=False),
                    sa.Column("low", sa.Float, nullable=True),
                    sa.Column("high", sa.Float, nullable=True))
    op.create_index("ix_health_rig_parameter_t", "health_points", ["rig_id", "parameter", "t"])
    op.create_table("limits",
                    sa.Column("rig_id", sa.String(200), sa.ForeignKey("rigs.id", ondelete="CASCADE"),
                              primary_key=True),
                    sa.Column("parameter", sa.String(100), primary_key=True),
                    sa.Column("value", sa.Float, nullable=False))


def downgrade() -> None:
    for table in ("limits", "health_points", "analyses", "events", "episodes", "commissionings", "rigs"):
        op.drop_table(table)
