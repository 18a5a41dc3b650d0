"""Store identity: a random id of this job database (``store_meta`` key ``store_id``).

Job file names carry it ("job-NNNNNNNN-<8 hex digits of the id>.h5"), so a new database on an old results
directory (its SQLite file deleted, job ids counting from 1 again) never takes an old store's files for
its own. Jobs submitted before keep the file names stored with them ("job-NNNNNNNN.h5").

Revision ID: 0004
Revises: 0003
Create Date: 2027-01-10
"""

import secrets

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

STORE_ID_KEY = "store_id"


def upgrade() -> None:
    store_meta = sa.table("store_meta", sa.column("key", sa.String), sa.column("value", sa.String))
    op.bulk_insert(store_meta, [{"key": STORE_ID_KEY, "value": secrets.token_hex(16)}])


def downgrade() -> None:
    op.execute(f"DELETE FROM store_meta WHERE key = '{STORE_ID_KEY}'")
