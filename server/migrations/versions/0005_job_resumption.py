"""job resumption

`jobs.resumed_after_attempts`: the job's `attempts` when a user last resumed it (0 for
every job stored before this revision, and for a job never resumed). A resumed job's tries
since then count against MOFQL_MAX_ATTEMPTS; `attempts` and `job_attempts` keep every try.
The downgrade drops the column: a resumed job then counts all its tries again, so one that
was resumed after failing may end failed on its next claim.

Revision ID: 0005
Revises: 0004
Create Date: 2027-01-20 10:30:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("resumed_after_attempts", sa.Integer(), server_default="0", nullable=False)
        )


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_column("resumed_after_attempts")
