"""worker readiness

`workers.ready_at`: when the worker had its compiled kernels loaded (or compiled) and began
claiming jobs; NULL while it warms up. /readyz counts only ready workers. Every worker
stored before this revision is taken as ready from its start. The downgrade drops the
column: /readyz then counts warming workers as alive again.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 04:20:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("workers", schema=None) as batch_op:
        batch_op.add_column(sa.Column("ready_at", sa.DateTime(), nullable=True))
    op.execute("UPDATE workers SET ready_at = started_at")


def downgrade() -> None:
    with op.batch_alter_table("workers", schema=None) as batch_op:
        batch_op.drop_column("ready_at")
