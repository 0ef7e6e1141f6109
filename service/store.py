"""Persistence: SQLite for job records, files for films. The only module with SQL.

A job record is a JSON document keyed by id (plus the columns the list filters on); the film
of a job is jobs/<id>/film.npz, written atomically after every pass. A batch record is a JSON
document too; a batch's submissions and output files live under batches/<id>/.
"""
from __future__ import annotations

import json
import shutil
import sqlite3
import threading
from pathlib import Path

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


class Store:
    def __init__(self, data_dir: Path):
        self.root = Path(data_dir)
        (self.root / "jobs").mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.root / "paintfarm.sqlite3", check_same_thread=False,
                                   isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)

    def job_dir(self, job_id: str) -> Path:
        return self.root / "jobs" / job_id

    def film_path(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "film.npz"

    def save(self, record: dict) -> None:
        with self._lock:
            self._db.execute(
                "INSERT INTO jobs (id, status, created_at, record) VALUES (?, ?, ?, ?) "
                "ON CONFLICT(id) DO UPDATE SET status = excluded.status, record = excluded.record",
                (record["id"], record["status"], record["created_at"], json.dumps(record)))

    def load_all(self) -> list[dict]:
        with self._lock:
            rows = self._db.execute("SELECT record FROM jobs ORDER BY created_at").fetchall()
        return [json.loads(r[0]) for r in rows]

    def delete(self, job_id: str) -> None:
        with self._lock:
            self._db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
        shutil.rmtree(self.job_dir(job_id), ignore_errors=True)

    # --- batches: a record per batch; its submissions and outputs under batches/<id>/ ---------
    def batch_dir(self, batch_id: str) -> Path:
        return self.root / "batches" / batch_id

    def save_batch(self, batch_id: str, created_at: float, record_json: str) -> None:
        with self._lock:
            self._db.execute(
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
