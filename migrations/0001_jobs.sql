-- The job queue (shared/design/service.md). Times are milliseconds since the Unix epoch.
-- The CHECK constraints enforce the state machine's invariants, so no code path can store a
-- running job without a lease or a finished job with one.
CREATE TABLE jobs (
    seq              INTEGER PRIMARY KEY AUTOINCREMENT,
    id               TEXT    NOT NULL UNIQUE,
    tenant           TEXT    NOT NULL DEFAULT 'local',
    state            TEXT    NOT NULL CHECK (state IN ('queued', 'running', 'retrying', 'succeeded', 'failed', 'cancelled')),
    priority         INTEGER NOT NULL DEFAULT 0,
    attempt          INTEGER NOT NULL DEFAULT 0 CHECK (attempt >= 0),
    max_attempts     INTEGER NOT NULL DEFAULT 3 CHECK (max_attempts >= 1),
    stage            TEXT,
    progress         REAL    NOT NULL DEFAULT 0 CHECK (progress >= 0 AND progress <= 1),
    stages           TEXT    NOT NULL DEFAULT '[]',
    error            TEXT,
    errors           TEXT    NOT NULL DEFAULT '[]',
    config           TEXT    NOT NULL DEFAULT '{}',
    input_name       TEXT,
    input_bytes      INTEGER NOT NULL DEFAULT 0,
    lease_owner      TEXT,
    lease_token      TEXT,
    lease_expires_at INTEGER,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    run_after        INTEGER NOT NULL,
    created_at       INTEGER NOT NULL,
    started_at       INTEGER,
    finished_at      INTEGER,
    CHECK ((state = 'running') = (lease_token IS NOT NULL AND lease_expires_at IS NOT NULL)),
    CHECK ((state IN ('succeeded', 'failed', 'cancelled')) = (finished_at IS NOT NULL))
);

CREATE INDEX jobs_claimable ON jobs (state, run_after, priority, seq);
CREATE INDEX jobs_by_tenant ON jobs (tenant, seq);
