"""episode probes, job quality, evaluations

The probe of the current policy on the episodes that have one (`episode_metrics.probe`),
the harness's evaluation of a succeeded job's policy (`evaluations`) and its headline
figures on the job (`jobs.quality`). Jobs that succeeded before this revision have no
evaluation.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-20 09:12:41.118302
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("episode_metrics", schema=None) as batch_op:
        batch_op.add_column(sa.Column("probe", sa.JSON(), nullable=True))
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("quality", sa.JSON(), nullable=True))
    op.create_table(
        "evaluations",
        sa.Column("job_pk", sa.Integer(), nullable=False),
        sa.Column("data", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(
            ["job_pk"], ["jobs.pk"], name=op.f("fk_evaluations_job_pk_jobs"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("job_pk", name=op.f("pk_evaluations")),
    )


def downgrade() -> None:
    op.drop_table("evaluations")
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_column("quality")
    with op.batch_alter_table("episode_metrics", schema=None) as batch_op:
        batch_op.drop_column("probe")
