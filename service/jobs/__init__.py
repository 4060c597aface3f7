"""Jobs: typed records, the SQL (``repository``) and the rules (``service``).

Where a request becomes a job: :meth:`JobService.accept`; where a job changes state:
:class:`Transitions` (claim, heartbeat, finish, fail, retry, cancel, give up, sweep).
"""

from .records import JobRecord, failure_fields, new_job_record, outcome_fields
from .service import JobService, Priority, Sweep, Transitions, worker_identity

__all__ = [
    "JobRecord",
    "JobService",
    "Priority",
    "Sweep",
    "Transitions",
    "failure_fields",
    "new_job_record",
    "outcome_fields",
    "worker_identity",
]
