from fastapi import APIRouter

from ..deps import Manager
from ..jobs import JobStatus
from ..schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health)
def health(manager: Manager):
    backend = manager.backend
    counts = {s.value: 0 for s in JobStatus}
    for job in manager.list():
        counts[job.status.value] += 1
    return Health(status="ok", backend=backend.name, workers=backend.size,
                  worker_pids=backend.pids(), worker_restarts=backend.crashes, jobs=counts)
