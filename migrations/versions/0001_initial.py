"""Initial schema: API keys, plans, telemetry, idempotency keys.

Revision ID: 0001
Revises:
"""

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

JSONB = postgresql.JSONB(astext_type=sa.Text())


def _ts(name: str, nullable: bool = False) -> sa.Column:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable)


def upgrade() -> None:
    op.create_table(
        "api_keys",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("name", sa.String(120), nullable=False),
        sa.Column("role", sa.String(16), nullable=False),
        sa.Column("vehicle_id", sa.String(64), nullable=True),
        sa.Column("key_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("prefix", sa.String(16), nullable=False),
        _ts("created_at"),
        _ts("revoked_at", nullable=True),
    )
    op.create_table(
        "plans",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("platform", sa.String(8), nullable=False),
        sa.Column("vehicle_id", sa.String(64), nullable=False),
        sa.Column("planner", sa.String(16), nullable=False),
        sa.Column("mission", JSONB, nullable=False),
        sa.Column("options", JSONB, nullable=False),
        sa.Column("progress", JSONB, nullable=False),
        sa.Column("result", JSONB, nullable=True),
        sa.Column("llm", JSONB, nullable=True),
        sa.Column("execution", JSONB, nullable=True),
        sa.Column("error", sa.Text, nullable=True),
        sa.Column("attempts", sa.Integer, nullable=False),
        sa.Column("job_id", sa.Integer, nullable=True),
        sa.Column("version", sa.Integer, nullable=False),
        sa.Column("created_by", sa.String(32), sa.ForeignKey("api_keys.id"), nullable=True),
        _ts("created_at"),
        _ts("updated_at"),
        _ts("started_at", nullable=True),
        _ts("finished_at", nullable=True),
    )
    for col in ("status", "platform", "vehicle_id", "created_at"):
        op.create_index(f"ix_plans_{col}", "plans", [col])
    op.create_table(
        "telemetry",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column(
            "plan_id", sa.String(32), sa.ForeignKey("plans.id", ondelete="CASCADE"), nullable=False
        ),  # fmt: skip
        sa.Column("seq", sa.Integer, nullable=False),
        sa.Column("step_index", sa.Integer, nullable=False),
        sa.Column("state", JSONB, nullable=False),
        _ts("measured_at"),
        sa.Column("wave_hs", sa.Float, nullable=True),
        sa.Column("request_hash", sa.String(64), nullable=False),
        sa.Column("decision", JSONB, nullable=False),
        _ts("received_at"),
        sa.UniqueConstraint("plan_id", "seq", name="uq_telemetry_plan_seq"),
    )
    op.create_index("ix_telemetry_plan_id", "telemetry", ["plan_id"])
    op.create_table(
        "idempotency_keys",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("principal", sa.String(32), nullable=False),
        sa.Column("key", sa.String(200), nullable=False),
        sa.Column("request_hash", sa.String(64), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("status_code", sa.Integer, nullable=True),
        sa.Column("response", JSONB, nullable=True),
        sa.Column("location", sa.String(200), nullable=True),
        _ts("created_at"),
        sa.UniqueConstraint("principal", "key", name="uq_idempotency_principal_key"),
    )


def downgrade() -> None:
    op.drop_table("idempotency_keys")
    op.drop_table("telemetry")
    op.drop_table("plans")
    op.drop_table("api_keys")
