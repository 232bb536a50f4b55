"""token revocation, expiry and read-only scope; the auth switch

A token can be read-only (`api_tokens.read_only`), expire (`expires_at`) and be revoked
(`revoked_at`; its row stays). `auth_settings` holds one row: whether /v1 needs a token.
A database that has tokens when it is upgraded starts with auth on, as it was.

The downgrade cannot keep what 0002 does not know: it disables every revoked, expiring or
read-only token (its hash is overwritten, so no token matches it) rather than let the old
code take it for a valid token with every right. Their rows stay, so auth stays on under
the old code, which requires a token while any row exists.

Revision ID: 0003
Revises: 0002
Create Date: 2027-01-08 14:03:27.402915
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("read_only", sa.Boolean(), server_default=sa.false(), nullable=False)
        )
        batch_op.add_column(sa.Column("expires_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("revoked_at", sa.DateTime(), nullable=True))
    op.create_table(
        "auth_settings",
        sa.Column("pk", sa.Integer(), autoincrement=False, nullable=False),
        sa.Column("required", sa.Boolean(), nullable=False),
        sa.CheckConstraint("pk = 1", name=op.f("ck_auth_settings_one_row")),
        sa.PrimaryKeyConstraint("pk", name=op.f("pk_auth_settings")),
    )
    op.execute(
        "INSERT INTO auth_settings (pk, required) SELECT 1, EXISTS (SELECT 1 FROM api_tokens)"
    )


def downgrade() -> None:
    tokens = sa.table(
        "api_tokens",
        sa.column("pk", sa.Integer()),
        sa.column("token_hash", sa.String()),
        sa.column("read_only", sa.Boolean()),
        sa.column("expires_at", sa.DateTime()),
        sa.column("revoked_at", sa.DateTime()),
    )
    op.execute(
        tokens.update()
        .where(
            sa.or_(
                tokens.c.revoked_at.is_not(None),
                tokens.c.expires_at.is_not(None),
                tokens.c.read_only,
            )
        )
        .values(token_hash=sa.literal("disabled-") + sa.cast(tokens.c.pk, sa.String()))
    )
    op.drop_table("auth_settings")
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.drop_column("revoked_at")
        batch_op.drop_column("expires_at")
        batch_op.drop_column("read_only")
