"""Persistence: SQLite for job records, files for films. The only module with SQL.

A job record (service.jobs.records.JobRecord) is stored as its JSON keyed by id (plus the columns
the list filters on); the film of a job is jobs/<id>/film.npz, written atomically and durably
after every pass, its checksum in the record (service.jobs.recovery checks it at start). A
database that cannot be read stops the start with StoreDamaged, which names the file. A batch
record is a JSON document too; a batch's submissions and output files live under batches/<id>/.

Writes are durable when they return: the database runs with synchronous=FULL, so a committed
record survives a crash of the service and a power cut. One fsync per write would cap the
service at the disk's fsync rate (about 5 ms here: under 200 POST /jobs a second), so writes are
group-committed: a writer that finds a commit in flight queues its statement and waits; when
that commit ends, one waiter commits everything queued meanwhile in one transaction (one fsync),
and each writer returns only once its own statement is committed (docs/architecture.md).
"""
from __future__ import annotations

import shutil
import sqlite3
import sys
import threading
from pathlib import Path

from pydantic import ValidationError

from service.jobs.records import JobRecord

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    status TEXT NOT NULL,
    created_at REAL NOT NULL,
    record TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status);
CREATE TABLE IF NOT EXISTS batches (
    id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    record TEXT NOT NULL
);
"""


#: The database file's name in the data folder.
DB_NAME = "paintfarm.sqlite3"


class StoreDamaged(RuntimeError):
    """The SQLite file cannot be read: the message names it and says what to do."""


class _Write:
    """One statement waiting for its group commit."""
    __slots__ = ("sql", "params", "done", "error")

    def __init__(self, sql: str, params: tuple):
        self.sql, self.params, self.done, self.error = sql, params, False, None


class Store:
    def __init__(self, data_dir: Path):
        self.root = Path(data_dir)
        (self.root / "jobs").mkdir(parents=True, exist_ok=True)
        #: Held while the connection is used (a commit, a read).
        self._lock = threading.Lock()
        #: Guards the queue of writes and whether a commit is in flight; waiters sleep on it.
        self._queue_cv = threading.Condition(threading.Lock())
        self._queue: list[_Write] = []
        self._committing = False
        #: Transactions committed, and statements in them (tests read these: group commit).
        self.commits = 0
        self.writes = 0
        path = self.root / DB_NAME
        try:
            self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            # FULL: a committed record survives a power cut, not only a crash of the service (its
            # film, written before it, is fsynced too: tracer.durable).
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(SCHEMA)
            check = self._db.execute("PRAGMA quick_check").fetchone()[0]
            if check != "ok":
                raise sqlite3.DatabaseError(check)
            self._db.execute("SELECT id, record FROM jobs").fetchall()  # every page of the tables
            self._db.execute("SELECT id, record FROM batches").fetchall()
        except sqlite3.DatabaseError as err:
            raise StoreDamaged(
                f"{path}: the job database is damaged ({err}). Stop paintfarm, move the file "
                f"aside (with any {DB_NAME}-wal and -shm beside it; `sqlite3 FILE .recover` may "
                f"save its records) or restore it from a backup, then start again: without it a "
                f"new, empty database is made; the job files under {self.root / 'jobs'} stay.") from None

    def job_dir(self, job_id: str) -> Path:
        return self.root / "jobs" / job_id

    def film_path(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "film.npz"

    def _write(self, sql: str, params: tuple) -> None:
        """Run one statement durably: return once a transaction holding it is committed (group
        commit: see the module's docstring). Raises what its commit raised."""
        item = _Write(sql, params)
        with self._queue_cv:
            self._queue.append(item)
            while not item.done and self._committing:
                self._queue_cv.wait()
            if item.done:  # another writer committed it with its own group
                if item.error is not None:
                    raise item.error
                return
            self._committing = True  # lead: commit everything queued, this write among it
            group, self._queue = self._queue, []
        try:
            self._commit(group)
        except BaseException as err:  # nobody in the group may think its write committed
            for w in group:
                w.error = w.error or err
            raise
        finally:
            with self._queue_cv:
                for w in group:
                    w.done = True
                self._committing = False
                self._queue_cv.notify_all()
        if item.error is not None:
            raise item.error

    def _commit(self, group: list[_Write]) -> None:
        """Commit the group in one transaction; if that fails, each statement alone, so that
        only a statement that cannot be committed fails its writer."""
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    for w in group:
                        self._db.execute(w.sql, w.params)
                    self._db.execute("COMMIT")
                except BaseException:
                    self._db.execute("ROLLBACK")
                    raise
                self.commits += 1
                self.writes += len(group)
                return
            except sqlite3.Error:
                if len(group) == 1:
                    group[0].error = sys.exc_info()[1]
                    return
            for w in group:
                try:
                    self._db.execute(w.sql, w.params)  # autocommit: its own transaction
                    self.commits += 1
                    self.writes += 1
                except sqlite3.Error as err:
                    w.error = err

    def save(self, record: JobRecord) -> None:
        self._write(
            "INSERT INTO jobs (id, status, created_at, record) VALUES (?, ?, ?, ?) "
            "ON CONFLICT(id) DO UPDATE SET status = excluded.status, record = excluded.record",
            (record.id, record.status.value, record.created_at, record.to_json()))

    def load_all(self) -> list[JobRecord]:
        """Every readable record, oldest first; a record that cannot be read is left out (and
        named on stderr) so that one damaged row does not stop the service."""
        with self._lock:
            rows = self._db.execute("SELECT id, record FROM jobs ORDER BY created_at").fetchall()
        out = []
        for job_id, text in rows:
            try:
                out.append(JobRecord.model_validate_json(text))
            except ValidationError as err:
                print(f"paintfarm: job {job_id}: record unreadable, left out: {err}", file=sys.stderr)
        return out

    def delete(self, job_id: str) -> None:
        self._write("DELETE FROM jobs WHERE id = ?", (job_id,))
        shutil.rmtree(self.job_dir(job_id), ignore_errors=True)

    # --- batches: a record per batch; its submissions and outputs under batches/<id>/ ---------
    def batch_dir(self, batch_id: str) -> Path:
        return self.root / "batches" / batch_id

    def save_batch(self, batch_id: str, created_at: float, record_json: str) -> None:
        self._write(
            "INSERT INTO batches (id, created_at, record) VALUES (?, ?, ?) "
            "ON CONFLICT(id) DO UPDATE SET record = excluded.record",
            (batch_id, created_at, record_json))

    def load_batches(self) -> list[str]:
        with self._lock:
            rows = self._db.execute("SELECT record FROM batches ORDER BY created_at").fetchall()
        return [r[0] for r in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()
