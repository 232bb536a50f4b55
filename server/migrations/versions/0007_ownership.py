"""ownership: the admin scope, the token of a sweep, idempotency keys per token

`api_tokens.admin`: a token that sees and manages every job and sweep. `sweeps.token_pk`:
the token that created a sweep; an existing sweep gets the token of its cells when they all
have one and the same, else none (then only admin and read-only tokens see it, as a job
without a token). `idempotency_keys` gets a primary key of its own (`pk`) and `token_pk`,
the token that submitted (NULL while auth was off; deleting the token deletes its keys): a
key is unique per token, and once among the submissions without a token (two partial
unique indexes), so two tokens may both use "k". An existing key gets the token of the job
it answered. The table is rebuilt (its primary key changes): copied aside, made anew, filled.

The downgrade drops the admin scope (an admin token becomes a full one, which sees every job
under the older code anyway) and the sweeps' token. Keys become global again: a key used
by more than one token (or by a token and without one) is deleted for all of them rather
than let the older code hand one token's job to another; a resubmission with it then
creates a new job.

Revision ID: 0007
Revises: 0006
Create Date: 2027-01-20 10:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None

ASIDE = "idempotency_keys_aside"
COLUMNS = ("key", "request_hash", "status_code", "response", "created_at")


def _keys(name: str, *extra: sa.ColumnClause) -> sa.TableClause:
    return sa.table(
        name,
        *extra,
        sa.column("key", sa.String()),
        sa.column("request_hash", sa.String()),
        sa.column("status_code", sa.Integer()),
        sa.column("response", sa.JSON()),
        sa.column("created_at", sa.DateTime()),
    )


def _set_aside() -> None:
    """Copy idempotency_keys to a plain table and drop it, freeing its constraints' names."""
    op.execute(f"CREATE TABLE {ASIDE} AS SELECT * FROM idempotency_keys")
    op.drop_table("idempotency_keys")


def upgrade() -> None:
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("admin", sa.Boolean(), server_default=sa.false(), nullable=False)
        )

    with op.batch_alter_table("sweeps", schema=None) as batch_op:
        batch_op.add_column(sa.Column("token_pk", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(
            batch_op.f("fk_sweeps_token_pk_api_tokens"),
            "api_tokens",
            ["token_pk"],
            ["pk"],
            ondelete="SET NULL",
        )
        batch_op.create_index(batch_op.f("ix_sweeps_token_pk"), ["token_pk"], unique=False)
    sweeps = sa.table("sweeps", sa.column("pk", sa.Integer()), sa.column("token_pk", sa.Integer()))
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String()),
        sa.column("sweep_pk", sa.Integer()),
        sa.column("token_pk", sa.Integer()),
    )
    cells = sa.select(jobs.c.token_pk).where(jobs.c.sweep_pk == sweeps.c.pk)
    op.execute(
        sweeps.update()
        .where(
            # every cell has a token (COUNT(token_pk) counts the non-NULL ones), the same one
            sa.select(sa.func.count()).where(jobs.c.sweep_pk == sweeps.c.pk).scalar_subquery()
            == sa.select(sa.func.count(jobs.c.token_pk))
            .where(jobs.c.sweep_pk == sweeps.c.pk)
            .scalar_subquery(),
            sa.select(sa.func.count(sa.distinct(jobs.c.token_pk)))
            .where(jobs.c.sweep_pk == sweeps.c.pk)
            .scalar_subquery()
            == 1,
        )
        .values(token_pk=cells.with_only_columns(sa.func.min(jobs.c.token_pk)).scalar_subquery())
    )

    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.create_index("ix_jobs_token_pk_pk", ["token_pk", "pk"], unique=False)

    _set_aside()
    op.create_table(
        "idempotency_keys",
        sa.Column("pk", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("token_pk", sa.Integer(), nullable=True),
        sa.Column("key", sa.String(length=255), nullable=False),
        sa.Column("request_hash", sa.String(length=64), nullable=False),
        sa.Column("status_code", sa.Integer(), nullable=False),
        sa.Column("response", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(
            ["token_pk"],
            ["api_tokens.pk"],
            name=op.f("fk_idempotency_keys_token_pk_api_tokens"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("pk", name=op.f("pk_idempotency_keys")),
    )
    op.create_index(
        "ix_idempotency_keys_token_pk_key",
        "idempotency_keys",
        ["token_pk", "key"],
        unique=True,
        sqlite_where=sa.text("token_pk IS NOT NULL"),
        postgresql_where=sa.text("token_pk IS NOT NULL"),
    )
    op.create_index(
        "ix_idempotency_keys_key",
        "idempotency_keys",
        ["key"],
        unique=True,
        sqlite_where=sa.text("token_pk IS NULL"),
        postgresql_where=sa.text("token_pk IS NULL"),
    )
    aside = _keys(ASIDE)
    answered = (
        sa.select(jobs.c.token_pk)
        .where(jobs.c.id == aside.c.response["id"].as_string())
        .scalar_subquery()
    )
    op.execute(
        _keys("idempotency_keys", sa.column("token_pk", sa.Integer()))
        .insert()
        .from_select(
            ["token_pk", *COLUMNS],
            sa.select(answered, *(aside.c[name] for name in COLUMNS)).order_by(aside.c.created_at),
        )
    )
    op.drop_table(ASIDE)


def downgrade() -> None:
    keys = _keys("idempotency_keys", sa.column("token_pk", sa.Integer()))
    op.execute(
        keys.delete().where(
            keys.c.key.in_(sa.select(keys.c.key).group_by(keys.c.key).having(sa.func.count() > 1))
        )
    )
    _set_aside()
    op.create_table(
        "idempotency_keys",
        sa.Column("key", sa.String(length=255), nullable=False),
        sa.Column("request_hash", sa.String(length=64), nullable=False),
        sa.Column("status_code", sa.Integer(), nullable=False),
        sa.Column("response", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("key", name=op.f("pk_idempotency_keys")),
    )
    aside = _keys(ASIDE)
    op.execute(
        _keys("idempotency_keys")
        .insert()
        .from_select(list(COLUMNS), sa.select(*(aside.c[name] for name in COLUMNS)))
    )
    op.drop_table(ASIDE)

    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index("ix_jobs_token_pk_pk")
    with op.batch_alter_table("sweeps", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_sweeps_token_pk"))
        batch_op.drop_constraint(batch_op.f("fk_sweeps_token_pk_api_tokens"), type_="foreignkey")
        batch_op.drop_column("token_pk")
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.drop_column("admin")
