"""the token that submitted a job

`jobs.token_pk`: the API token a job was submitted with (NULL when authentication was
off, or for the jobs stored before this revision), for the per-token quota of queued jobs.
Deleting a token's row leaves its jobs with NULL.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 01:40:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("token_pk", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(
            batch_op.f("fk_jobs_token_pk_api_tokens"),
            "api_tokens",
            ["token_pk"],
            ["pk"],
            ondelete="SET NULL",
        )
        batch_op.create_index("ix_jobs_token_pk_status", ["token_pk", "status"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index("ix_jobs_token_pk_status")
        batch_op.drop_constraint(batch_op.f("fk_jobs_token_pk_api_tokens"), type_="foreignkey")
        batch_op.drop_column("token_pk")
