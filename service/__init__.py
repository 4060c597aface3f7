"""gridplan's HTTP service: POST /plan on a durable job queue over a local process pool.

Where a request becomes a job, a job a planner call, and a path a database row:

* ``routes/plan.py`` validates the request (``intake.py``) and accepts it through
  ``jobs/service.py`` (``JobService.accept``: the ``queued`` row, fsync'd, via the
  group-committing writer in ``store.py``),
* ``queue/`` moves the job id to a backend (``local``: a pool of worker processes;
  ``celery``: ``gridplan worker`` processes through a broker),
* ``worker.py`` runs ``planners.plan`` inside a worker process,
* every state change (claim, lease renewal, finish, retry, cancel, give up, sweep) is a
  rule of ``jobs/service.py`` over the SQL of ``jobs/repository.py``.

Worker processes import ``service.worker`` alone, so this package imports nothing on
its own: the web stack stays out of the pool. Entry points: ``service.app.create_app``
and ``service.cli.main``.
"""
